"""The report's robot tables (Sec. V-C): the policy's settings beside the thesis's, the threshold and
the rule that chose it, every course against the application's targets, and each course's switches
and predicted roughness. All from metrics/traverse.json (stage traverse)."""

from __future__ import annotations

from src.core.config.robot import STATES, TERRAINS
from src.report import thesis
from src.report.cells import Cell, Table, label, ours, thesis_cell
from src.report.formatting import format_number
from src.report.inputs import TRAVERSE_METRICS, ReportInputs, default_course, ordered
from src.robot.records import CAUSES
from src.robot.scoring import TARGET_DEFORMABLE_SEEN, TARGET_LATENCY_FRAMES, TARGET_WRONG_SHARE

CHANGE_TITLES = {"flat": "flat", "rough": "rough", "deformable": "deformable (sand/grass)"}
CAUSE_TITLES = {"segmentation": "segmentation", "roughness_threshold": "roughness: the threshold",
                "roughness_branch": "roughness: the branch", "policy_carry": "carried by confirm/hold"}
TARGET_TITLES = {"wrong_state_share": f"wrong-state frames ≤ {TARGET_WRONG_SHARE:.0%}",
                 "no_missed_switch": "no missed switch",
                 "bent_latency": f"switches into bent within {TARGET_LATENCY_FRAMES} frames of the reference",
                 "deformable_seen": f"deformable ground seen so on ≥ {TARGET_DEFORMABLE_SEEN:.0%} of its frames"}


def section_vc(inputs: ReportInputs) -> Table:
    """Sec. V-C: the policy's settings beside the thesis's, and how the default drive went."""
    metrics, file = inputs.traverse, TRAVERSE_METRICS
    course = f"courses.{default_course(inputs.traverse)}"
    not_given = Cell("not given", "thesis")
    rows = [
        [label("roughness threshold (cm, on the model's output)"), thesis_cell(thesis.ROBOT_THRESHOLD_CM),
         ours(metrics, file, "roughness_threshold.cm", digits=4)],
        [label("share of ROI pixels above it that means rough (strictly more)"),
         Cell("majority", "thesis", note="Sec. V-C"), ours(metrics, file, "majority_fraction", digits=2)],
        [label("share of sand/grass pixels that means deformable"), not_given,
         ours(metrics, file, "deformable_fraction", digits=2)],
        *([label(f"{state}: {what}"), thesis_cell(thesis.ROBOT_STATES[state][key]),
           ours(metrics, file, f"states.{state}.{key}", digits=2)]
          for state in STATES
          for key, what in (("com_height_m", "CoM height (m)"), ("support_polygon_m2", "support polygon (m²)"))),
        [label("camera rate (frames/s)"), thesis_cell(thesis.ROBOT_FRAME_RATE_HZ),
         ours(metrics, file, "frame_rate_hz", digits=0)],
        [label("hold after rough → flat (m at m/s → frames)"), Cell("not given", "thesis", note=thesis.ROBOT_RULE),
         ours(metrics, file, "hold_frames", digits=0)],
        [label("frames in a row before flat → bent"), not_given, ours(metrics, file, "confirm_frames", digits=0)],
        [label("default drive: frames"), not_given, ours(metrics, file, f"{course}.frames", digits=0)],
        [label("… wrong-state frames"), not_given, ours(metrics, file, f"{course}.wrong_state_frames", digits=0)],
        [label("… stretched on rough/deformable ground (unsafe)"), not_given,
         ours(metrics, file, f"{course}.wrong_state.stretched_on_rough", digits=0)],
        [label("… stretched inside the hold (unsafe: wheels still on the patch)"), not_given,
         ours(metrics, file, f"{course}.wrong_state.stretched_in_hold", digits=0)],
        [label("… bent on flat ground outside the hold (costs energy, Fig. 10)"), not_given,
         ours(metrics, file, f"{course}.wrong_state.bent_on_flat", digits=0)],
        [label("… state toggles"), not_given, ours(metrics, file, f"{course}.toggles", digits=0)],
        [label("… state toggles of the reference (the policy fed the ground truth)"), not_given,
         ours(metrics, file, f"{course}.expected_toggles", digits=0)],
        [label("… terrain changes the reference follows and ours does not"), not_given,
         ours(metrics, file, f"{course}.missed_switches", digits=0)],
        [label("… share of frames whose terrain the model saw right"), not_given,
         ours(metrics, file, f"{course}.terrain_accuracy", digits=3)],
    ]
    return Table("section-vc", "Robot application: the CoM policy over the synthetic drives", "Sec. V-C, Figs. 9/10",
                 f"stage traverse → {file}", ("what", "thesis", "ours"), rows,
                 ["The thesis ran CENTAURO over an artificial rough patch and shows the hip torques (Fig. 10), no "
                  "counts; ours are rendered drives (the default: flat → rough → flat, grass, sand; "
                  "src/robot/drive.py) through the deployed model and the policy, scored against the same policy fed "
                  "the ground truth. Sand and grass: the class decides and the robot goes bent (roughness means "
                  "little on deformable ground, Sec. V; the large support polygon is the stable one, Sec. V-C).",
                  threshold_note(inputs)])


def threshold_note(inputs: ReportInputs) -> str:
    """Where the threshold came from."""
    threshold = inputs.traverse["roughness_threshold"]
    if "calibration" not in threshold:
        return (f"The threshold {format_number(threshold['cm'], 4)} cm is set by hand ({threshold['source']}), not "
                "calibrated; the thesis's 0.3 cm is on its own model's output (footnote 2 allows rescaling it).")
    return (f"The threshold is not the thesis's 0.3 cm on the output: the study's model predicted 0.05–1.4 cm for "
            f"0–3.7 cm of ground truth (Sec. IV-B.2), ours predicts its own range. It is {threshold['source']}, "
            "by the rule in the table below, which no drive sees.")


def robot_threshold(inputs: ReportInputs) -> Table:
    """The calibration's inputs: the cut on the ground truth, the rates and medians, the threshold."""
    metrics, file = inputs.traverse, TRAVERSE_METRICS
    threshold = metrics["roughness_threshold"]
    if "calibration" not in threshold:
        rows = [[label("threshold (cm)"), ours(metrics, file, "roughness_threshold.cm", digits=4)],
                [label("source"), label(threshold["source"])]]
        notes = ["Set by hand: no calibration ran. With robot.roughness_threshold_cm null, stage export_model "
                 "chooses it on the val split."]
    else:
        key = "roughness_threshold.calibration"
        rows = [[label("ground-truth cut (cm): the thesis's 0.3 cm, taken as roughness on the ground"),
                 ours(metrics, file, f"{key}.cut_cm", digits=3)],
                [label("valid val pixels"), ours(metrics, file, f"{key}.pixels", digits=0)],
                [label("… with ground truth above the cut"), ours(metrics, file, f"{key}.pixels_above_cut", digits=0)],
                [label("predicted median of those above the cut (cm)"),
                 ours(metrics, file, f"{key}.predicted_median_cm.above_cut", digits=4)],
                [label("predicted median of those below it (cm)"),
                 ours(metrics, file, f"{key}.predicted_median_cm.below_cut", digits=4)],
                [label("threshold on the output (cm)"), ours(metrics, file, f"{key}.threshold_cm", digits=4)],
                [label("share of the pixels above the cut predicted above the threshold"),
                 ours(metrics, file, f"{key}.true_positive_rate", digits=3)],
                [label("share of the pixels below the cut predicted above it"),
                 ours(metrics, file, f"{key}.false_positive_rate", digits=3)]]
        notes = [f"Rule: {threshold['calibration']['rule']} (the largest true-positive minus false-positive rate). "
                 "Computed by stage export_model on data/roughness/val with the deployed model, stored in its "
                 "metadata; the drives only read it. A frame is rough when more than the majority share of its ROI "
                 "pixels lie above the threshold."]
    return Table("robot-threshold", "The roughness threshold and the rule that chose it", "Sec. V-C, footnote 2",
                 f"stage traverse → {file} (roughness_threshold), from stage export_model", ("what", "ours"), rows,
                 notes)


def target_cell(course: dict, target: str) -> Cell:
    return label("met" if course["targets"][target] else "missed")


def traverse_courses(inputs: ReportInputs) -> Table:
    """Every course: its wrong-state frames, by cause, its switches and the targets."""
    metrics, file, rows = inputs.traverse, TRAVERSE_METRICS, []
    for name in metrics["course_order"]:
        course, key = metrics["courses"][name], f"courses.{name}"
        rows.append([label(name, f"seed {course['seed']}"), ours(metrics, file, f"{key}.frames", 0),
                     ours(metrics, file, f"{key}.wrong_state_frames", 0),
                     ours(metrics, file, f"{key}.wrong_state_share", 3),
                     *(ours(metrics, file, f"{key}.causes.{cause}", 0) for cause in CAUSES),
                     ours(metrics, file, f"{key}.missed_switches", 0),
                     ours(metrics, file, f"{key}.bent_latency_excess_frames", 0, note_if_null="no switch into bent"),
                     ours(metrics, file, f"{key}.deformable_seen_share", 3, note_if_null="no deformable ground"),
                     *(target_cell(course, target) for target in TARGET_TITLES)])
    return Table("traverse-courses", "Every course against the application's targets", "Sec. V-C",
                 f"stage traverse → {file} (courses)",
                 ("course", "frames", "wrong-state frames", "share", *(f"cause: {CAUSE_TITLES[c]}" for c in CAUSES),
                  "missed switches", "worst switch into bent (frames after the reference)",
                  "deformable seen as deformable", *(f"target: {title}" for title in TARGET_TITLES.values())), rows,
                 ["Each course has its own seed, segments, materials and light (traverse.courses); the first is the "
                  "default drive, the others were written before any ran and are not tuned. Causes, per wrong-state "
                  "frame (src/robot/scoring.py): seen wrong with sand/grass on one side (segmentation); rough seen "
                  "as flat or the reverse, where some threshold would have separated the frame from every frame of "
                  "the other terrain (the threshold) or none would (the branch); seen right, its state carried from "
                  "an earlier frame by the confirm window or the hold."])


def traverse_switches(inputs: ReportInputs) -> Table:
    """Frames from each ground-truth change of flat vs not-flat until the state follows, per course."""
    metrics, file, rows = inputs.traverse, TRAVERSE_METRICS, []
    for name in metrics["course_order"]:
        for index, switch in enumerate(metrics["courses"][name]["switches"]):
            key = f"courses.{name}.switches.{index}"
            rows.append([label(name), ours(metrics, file, f"{key}.frame", digits=0),
                         label(f"{CHANGE_TITLES.get(switch['from'], switch['from'])} → "
                               f"{CHANGE_TITLES.get(switch['to'], switch['to'])}"),
                         label(switch["target_state"]),
                         ours(metrics, file, f"{key}.latency_frames", digits=0,
                              note_if_null="never switched before the next change or the course's end"),
                         ours(metrics, file, f"{key}.expected_latency_frames", digits=0,
                              note_if_null="the hold outlasts the next change or the course")])
    return Table("traverse-switches", "Switch latency after each terrain change (frames)", "Sec. V-C",
                 f"stage traverse → {file} (courses.*.switches)",
                 ("course", "frame", "ground truth change", "state to reach", "ours",
                  "reference (policy on ground truth)"),
                 rows, ["The ground truth of a frame is the segment under most of its ROI. To bent, the reference "
                        "waits confirm_frames − 1 frames; to stretched, it holds for hold_frames, and where the next "
                        "change comes first it never stretches. Ours can be earlier where the model reacts to a "
                        "partly covered ROI."])


def traverse_roughness(inputs: ReportInputs) -> Table:
    """What the model predicted in the ROI on each ground-truth terrain of each course, beside the threshold."""
    metrics, file, rows = inputs.traverse, TRAVERSE_METRICS, []
    for name in metrics["course_order"]:
        for terrain in ordered(metrics["courses"][name]["roughness_by_terrain"], TERRAINS):
            key = f"courses.{name}.roughness_by_terrain.{terrain}"
            rows.append([label(name), label(CHANGE_TITLES.get(terrain, terrain)),
                         ours(metrics, file, f"{key}.frames", 0),
                         *(ours(metrics, file, f"{key}.median_cm.{stat}", 3) for stat in ("min", "median", "max")),
                         ours(metrics, file, f"{key}.p95_cm_median", 3),
                         *(ours(metrics, file, f"{key}.seen_as.{seen}", 0) for seen in TERRAINS)])
    threshold = format_number(float(metrics["roughness_threshold"]["cm"]), 4)
    return Table("traverse-roughness", "Predicted ROI roughness on each ground-truth terrain (cm)", "Sec. V-C",
                 f"stage traverse → {file} (courses.*.roughness_by_terrain)",
                 ("course", "ground truth", "frames", "ROI median: min", "ROI median: median", "ROI median: max",
                  "ROI 95th percentile (median)", "seen as flat", "seen as rough", "seen as deformable"), rows,
                 [f"Per frame, the median and 95th percentile of the predicted roughness in the ROI; the policy's "
                  f"threshold is {threshold} cm and a frame is rough when more than the majority share of its pixels "
                  "exceed it."])


def robot_tables(inputs: ReportInputs) -> list[Table]:
    return [section_vc(inputs), robot_threshold(inputs), traverse_courses(inputs), traverse_switches(inputs),
            traverse_roughness(inputs)]

"""Our SegNet's steps as SegNet-Tutorial's prototxts name them (conv1_1 ... conv5_3, decoder
conv5_3_D ... conv1_2_D, classifier conv1_1_D; VGG_ILSVRC_16_layers: the encoder's names), matched
against the prototxt's chain step by step: convolutions by name, poolings and upsamplings by position."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from torch import nn

from src.caffe_import.chain import Chain, ConvStep, PoolStep, UpsampleStep
from src.core.errors import DataError
from src.models.segnet import VGG16_STAGES, SegNet

CLASSIFIER = "conv1_1_D"


@dataclass
class Target:
    """One step of our network as the Caffe files name it: a convolution (with the BN after it, none
    for the classifier), a pooling or an unpooling of `stage` (1-5)."""

    kind: str
    name: str
    stage: int
    conv: nn.Conv2d | None = None
    norm: nn.BatchNorm2d | None = None


def segnet_plan(model: SegNet, network: str = "segnet") -> list[Target]:
    """Our SegNet's steps in the order of SegNet-Tutorial's prototxt, with its layer names: conv{s}_{i}
    and pool{s} per encoder stage; per decoder stage upsample{s}, then conv{s}_{k}_D for k from the
    stage's count down to 1 (down to 2 in stage 1, whose conv1_1_D is the classifier). VGG16: the
    encoder only."""
    plan = []
    for stage, blocks in enumerate(model.encoder, start=1):
        plan += [Target("conv", f"conv{stage}_{i}", stage, b[0], b[1]) for i, b in enumerate(blocks, start=1)]
        plan.append(Target("pool", f"pool{stage}", stage))
    if network == "vgg16":
        return plan
    counts = [count for _, count in VGG16_STAGES]
    for index, blocks in enumerate(model.decoder):
        stage = len(model.encoder) - index
        plan.append(Target("upsample", f"upsample{stage}", stage))
        plan += [Target("conv", f"conv{stage}_{counts[stage - 1] - j}_D", stage, b[0], b[1])
                 for j, b in enumerate(blocks)]
    plan.append(Target("conv", CLASSIFIER, 1, model.classifier, None))
    return plan


def match_plan(plan: list[Target], chain: Chain, path: Path) -> list[tuple[Target, object]]:
    """(target, chain step) pairs; DataError at the first step that does not fit the plan."""
    kinds = {"conv": ConvStep, "pool": PoolStep, "upsample": UpsampleStep}
    pairs = []
    for index, target in enumerate(plan):
        if index >= len(chain.steps):
            after = chain.steps[-1].layer.name if chain.steps else "its input"
            raise DataError(path, f"{target.name}: no such layer (the prototxt's chain ends after {after})")
        step = chain.steps[index]
        if not isinstance(step, kinds[target.kind]):
            raise DataError(path, f"layer {step.layer.name}: a {step.layer.type} layer where this SegNet has "
                                  f"{target.name}")
        if target.kind == "conv" and step.layer.name != target.name:
            raise DataError(path, f"layer {step.layer.name}: expected {target.name} here (SegNet-Tutorial's names)")
        pairs.append((target, step))
    if len(chain.steps) > len(plan):
        extra = chain.steps[len(plan)].layer
        raise DataError(path, f"layer {extra.name}: a {extra.type} layer after {plan[-1].name}, where this SegNet "
                              "ends")
    return pairs

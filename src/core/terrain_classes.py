"""The study's seven terrain labels (Table D.1), the one definition every layer shares:
0 sand, 1 wood, 2 stone, 3 metal, 4 road/sidewalk, 5 grass, 6 unlabelled (ignored by the loss).
A network predicts the first six; 6 is also what the confidence rule (Sec. III-A) gives a pixel."""

from __future__ import annotations

TERRAIN_LABELS = ("sand", "wood", "stone", "metal", "road_sidewalk", "grass", "unlabelled")
UNLABELLED = TERRAIN_LABELS.index("unlabelled")
NUM_TERRAIN_CLASSES = UNLABELLED          # the six classes a network predicts
TERRAIN_CLASSES = TERRAIN_LABELS[:NUM_TERRAIN_CLASSES]

# What the synthesized scenes and the traverse drive draw terrain with (src/data/textures.py): one
# texture per class, asphalt for road/sidewalk.
TERRAIN_MATERIALS = ("sand", "wood", "stone", "metal", "asphalt", "grass")

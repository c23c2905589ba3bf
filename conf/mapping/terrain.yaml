# Source classes -> the study's terrain labels (Table D.1). Every class not listed maps to
# `unlabelled` (label 6, ignored by the loss). Names must match the dataset's own class list
# exactly (ADE20K: the Name column of objectInfo150.txt; OpenSurfaces: label-substance-colors.csv);
# a name that the dataset does not define is an error.
labels: [sand, wood, stone, metal, road_sidewalk, grass, unlabelled]

# ADE20K SceneParsing (150 classes). ADE "path" holds both sand and road: its label is the
# config key terrain.path_class (default unlabelled), so it is not listed here.
ade20k:
  sand: sand
  rock, stone: stone
  road, route: road_sidewalk
  sidewalk, pavement: road_sidewalk
  grass: grass

# ADE20K full release (*_seg.png), by the names of its object index (objectnames).
ade20k_full:
  sand: sand
  rock, stone: stone
  road, route: road_sidewalk
  sidewalk, pavement: road_sidewalk
  grass: grass

# OpenSurfaces substances (the study takes wood and metal from here, Sec. IV-A.1).
opensurfaces:
  Metal: metal
  Stone: stone
  Wood: wood
  Wood - natural color: wood
  Wood - painted: wood

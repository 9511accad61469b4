# "CropTrack (Hungarian)": CropTrack with the same first-association cost solved as a linear
# assignment instead of greedily (paper, association ablation on AgriSORT-Grapes).
inherit: croptrack
first:
  association: {default: hungarian}

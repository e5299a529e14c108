"""The rope image domain (issue 5): a simulated rope poked on a table, seen by a 64×64 camera.

- `simulator`: the planar inextensible rope with a bending limit, random pokes (some miss), runs from random shapes;
  `state_distance` (nodes) and `curve_distance` (the rope as a curve, what an image can show).
- `render`: OpenCV camera frames over textured tables with lighting noise, the clean render of a rope state, and the
  background subtraction that gives the paper's grayscale frames in [-1, 1].
- `dataset`: `RopeData` (processed + raw frames, run / step, ground-truth nodes and actions, `pairs(k)`),
  `generate`, and `save` / `load` of the on-disk format (also reads a user's `runNN/img_XXXX.png` folder).
  `cigan data rope --runs N --out DIR` writes it.
- `check`: the exact feasibility check of a plan (fit the rope to each frame, gate, one-poke steps, matching ends),
  calibrated on real frames, with the control plans (crossfade, stay-then-jump, real paths) and the start/goal tasks.
- `model`, `classifier`: the DCGAN Causal InfoGAN for 64×64 frames and the paper's causal classifier.

Nothing heavy is imported here: import the submodule you need.
"""

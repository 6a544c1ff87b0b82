# Hot workpieces (+45 K) on a conveyor through the middle of the view, a second belt with warm parts
# (+8 K, in the human band) the other way; nobody in view.
name: conveyor-hot-parts
description: Hot parts (+45 K) and warm parts (+8 K) on two conveyors; nobody in view.
duration_s: 90
ambient_c: 22.0
conveyors:
  - {name: hot, rect: [0, 50, 160, 64], direction: "+x", speed_px_s: 12, spacing: 28, part_size: [9, 8], part_delta_k: 45}
  - {name: warm, rect: [0, 80, 160, 90], direction: "-x", speed_px_s: 6, spacing: 24, part_size: [6, 6], part_delta_k: 8}

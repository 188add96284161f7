# Parameters of poulbot_vision's detector node (ROS params-file format), at their defaults. The foreground
# settings (from foreground_mode on) are the same names as in `poulbot track`'s settings file.
/**:
  ros__parameters:
    calibration_file: ""          # required: camera_info YAML with arena_to_camera (poulbot calibrate)
    robot_ids: [poulbot1]
    # RGB 0..1 of front, rear-left, rear-right markers, 9 values per robot (the simulator's colour sets).
    marker_colours: [1.0, 0.0, 0.0, 0.0, 0.85, 0.0, 0.0, 0.2, 1.0,
                     1.0, 0.0, 1.0, 0.0, 0.9, 0.9, 1.0, 0.45, 0.0,
                     0.55, 0.0, 1.0, 0.6, 1.0, 0.0, 1.0, 0.0, 0.45]
    marker_height_m: 0.165
    min_marker_colourfulness: 110
    hue_tolerance_deg: 28.0
    max_fit_residual_m: 0.012
    publish_debug_image: false
    # Foreground.
    foreground_mode: colour       # colour (white-yellow chicks) or background (whatever differs from it)
    arena_size_m: 3.0             # the floor's side, in the calibration's unit (pixels on a pixel camera)
    chick_height_m: 0.04
    downsample: 2
    bin_size_m: 0.01
    min_brightness: 100           # colour mode
    min_yellowness: 30            # colour mode
    max_colourfulness: 150        # colour mode
    robot_mask_radius_m: 0.086
    contrast: auto                # background mode: dark, bright, either or auto
    background_source: median     # median (of the first frames), file, or running (updated where no animal is)
    background_file: ""           # background_source file: image of the empty scene
    background_frames: 50         # frames collected for the median before vision/foreground is published
    background_time_s: 120.0      # running background's time constant
    threshold: 0                  # grey levels; 0 = Otsu's, from the first frames
    roi_px: [0, 0, 0, 0]          # [x0, y0, x1, y1] pixels; all zeros = the whole image
    roi_polygon_px: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]  # x, y, ... (3 corners or more); all zeros = none
    min_blob_fraction: 0.25       # of one animal's pixels (animal_pixels), once known
    min_blob_pixels: 16           # colour mode: full-resolution pixels, until animal_pixels is known
    open_thickness_fraction: 0.8  # background mode: parts thinner than this fraction of the animals are cut
    animal_thickness_px: 0.0      # background mode: the animals' thickness in pixels; 0 = measured
    animal_pixels: 0.0            # one animal's pixels, from the tracker's animal model; 0 = not known

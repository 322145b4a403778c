# A young, grassed block at dusk, beyond what the packaged weights were trained on: narrow lanes
# (2.5 m) of young vines at budbreak, a sparse canopy with many gaps, a sward floor under tall
# grass and weeds, the sun at the horizon straight ahead on every other lane, thick haze, and a
# camera far darker, noisier, more blurred and more compressed than any trained, with its depth
# lost in patches. The example of `vinenav adapt` for the packaged weights (docs/perception.md,
# "Adapting to a new field").
random: 5151
name: dusk
vine_lines: 5
lane_width_m: 2.5
line_length_m: 60
lane_heading_deg: 0.0
vine_age: young
canopy: budbreak
canopy_density: 0.35
dead_vine_rate: 0.2
weed_density_per_m2: 2.8
grass_height_m: 0.5
ruts_depth_m: 0.0
colors: {soil: [0.24, 0.40, 0.12], sky: [0.85, 0.60, 0.45]}
sun: {azimuth_deg: 0.0, elevation_deg: 5.0, strength: 1.4}
look: {textures: true, shadows: false, background: true, objects: 10, fog_m: 40.0}
camera_effects: {exposure_ev: -1.6, auto_exposure_s: 0.0, white_balance: [1.35, 1.0, 0.7], noise_std: 18.0,
                 motion_blur_ms: 30.0, vignetting: 0.7, jpeg_quality: 15}
depth_effects: {edge_holes_px: 5, sun_dropout: 0.8, flying_pixels: 0.6, noise_k: 0.012}

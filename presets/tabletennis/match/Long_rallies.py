import bpy
settings = bpy.context.scene.tabletennis

settings.mode = 'rally'
settings.points = 5
settings.seed = 0
settings.first_server = 0
settings.rate_hz = 120.0
settings.player_0.kind = 'floating'
settings.player_0.handedness = 'right'
settings.player_0.height_m = 1.75
settings.player_0.strategy = 'shots'
settings.player_0.normal_noise_rad = 0.01
settings.player_0.speed_noise = 0.005
settings.player_1.kind = 'floating'
settings.player_1.handedness = 'right'
settings.player_1.height_m = 1.75
settings.player_1.strategy = 'shots'
settings.player_1.normal_noise_rad = 0.01
settings.player_1.speed_noise = 0.005

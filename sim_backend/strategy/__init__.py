"""The strategy level: when the ball starts toward a player, its strategy returns that player's next shot
(skill and landing target). `registry.STRATEGIES` names every implementation; `PlayerSpec.strategy`
picks one per player. MuJoCo-free: Blender's UI process reads the registry for its menu."""

"""The mixer, learned: per ball, how the commanded skill's stroke and the universal one blend, joint by
joint (config and reward, the learner, the bundle export); built on the ball-control learner."""

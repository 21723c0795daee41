name: dup
population:
  preferred_speed: {dist: uniform, min: 0.6, max: 1.0}
  preferred_speed: {dist: uniform, min: 0.7, max: 1.1}

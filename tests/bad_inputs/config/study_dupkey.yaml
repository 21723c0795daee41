users: 2
seed: 3
users: 4

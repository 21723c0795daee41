name: broken
boundary: [1, 2

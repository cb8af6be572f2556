# plateflow identify identify.yaml: the identified parameters (not identified: at their starts)
ball.inertia: custom
camera.latency: 0.0666666666666
ball.c: 0.6674600113222968
ball.damping: 0.05015108102382648
firmware.bandwidth: 39.999999999999936
motion.plate_offset: [0.0, 0.0, 0.07937916202566157]

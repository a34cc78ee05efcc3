"""The world: the ball and its flight, the robot with its bat (Pinocchio), and the PyBullet simulation of both."""

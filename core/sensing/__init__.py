"""Sensing: the two 1 kHz active cameras (vision) and the estimators of the ball's path (RLS, Kalman)."""

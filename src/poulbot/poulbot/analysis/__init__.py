"""From recordings to behavioural measures (paper, section VI): trajectories, per-chick features of the
individual test, Fisher's linear discriminant into the three classes, the group test's leadership measures, and
an HTML report. Plain Python (numpy, pyarrow, scikit-learn, matplotlib): importable without ROS, for notebooks."""

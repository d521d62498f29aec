"""
The stochasticity sweep of the paper (Section 4.4): plan, runs, summary, figures, report.

``raed experiment`` runs AURORA for every (method, environment stochasticity,
repetition) of one scenario, collects one summary row per run and draws the
paper's Fig. 3-6 from the run directories. The modules are independent of
rclpy; a run through the ROS graph is started as a ``raed cell`` subprocess.
"""

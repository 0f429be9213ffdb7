"""What runs while the robot moves: the pose tracker's model (``tracker``), the feedback
push (``feedback``) and episodes with recovery between pushes (``episode``); planning
supplies the plans (``docs/closed_loop.md``)."""

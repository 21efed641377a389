"""What the drone sees and what it learns from it.

``perception`` owns the simulated world (``perception.world``: procedural scenes, MuJoCo camera
rendering and ground truth), the trainee (the online-trained detector, its tracker and the
training round), the AP metrics and the frame sources. It may use ``flight`` for geometry; it never
imports ``policy`` or ``hil`` and never flies anything.
"""

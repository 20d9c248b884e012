"""The human body: URDF export (:mod:`.urdf`), Pinocchio model with named joints (:mod:`.model`),
and the exact symbolic statics of a held posture (:mod:`.statics`)."""

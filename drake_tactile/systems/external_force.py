"""External force on the held object: a world-frame force vector -> the plant's
``applied_spatial_force`` input.

Input ``force_W`` (3) [N], a force at the origin of ``body`` (the held ball's centre),
expressed in the world frame; output ``spatial_forces``, a list with one
``ExternallyAppliedSpatialForce`` (empty while the input is unconnected, so an unconnected
station input means "no push"). The output depends on the input alone, so a constant or
unconnected input is computed once, not every step.

Given several bodies (the held objects of a batched plant's copies), input ``force_W_k``
pushes body k, and the output lists a force for each connected input.
"""

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import ExternallyAppliedSpatialForce
from pydrake.systems.framework import LeafSystem


class ExternalForceOnBody(LeafSystem):
    def __init__(self, body):
        super().__init__()
        bodies = list(body) if isinstance(body, (list, tuple)) else [body]
        self._body_indices = [b.index() for b in bodies]
        names = ["force_W"] if len(bodies) == 1 else [f"force_W_{k}" for k in range(len(bodies))]
        self.force_ports = [self.DeclareVectorInputPort(n, 3) for n in names]
        self.force_port = self.force_ports[0]
        self.output_port = self.DeclareAbstractOutputPort(
            "spatial_forces",
            lambda: AbstractValue.Make([ExternallyAppliedSpatialForce()]),
            self._calc,
            prerequisites_of_calc={p.ticket() for p in self.force_ports},
        )

    def _calc(self, context, output):
        forces = []
        for port, body_index in zip(self.force_ports, self._body_indices):
            if not port.HasValue(context):
                continue
            f = np.asarray(port.Eval(context), dtype=float)
            if not np.all(np.isfinite(f)):
                raise RuntimeError(f"external force must be finite, got {f}")
            force = ExternallyAppliedSpatialForce()
            force.body_index = body_index
            force.p_BoBq_B = np.zeros(3)
            force.F_Bq_W = SpatialForce(np.zeros(3), f)
            forces.append(force)
        output.set_value(forces)

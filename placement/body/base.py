"""Body-model contract: forward kinematics and sensor mounting points for a Motion."""

from __future__ import annotations

from abc import ABC, abstractmethod

import torch

from placement.core.sites import SitePool


class BodyModel(ABC):
    """Maps local joint rotations and root translation to global rotations and positions.

    Every body model (the built-in :class:`~placement.body.skeleton.Skeleton`, SMPL through smplx)
    works on torch tensors batched over any leading dimensions.
    """

    @abstractmethod
    def kinematics(
        self, rotations: torch.Tensor, translation: torch.Tensor, sites: SitePool | None
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor | None]:
        """Global rotations, joint positions and mounting points in one kinematic pass.

        Parameters
        ----------
        rotations : Tensor, shape (..., 24, 3, 3)
            Local joint rotations.
        translation : Tensor, shape (..., 3)
            Root position, metres.
        sites : SitePool or None
            The sites whose mounting points are wanted; ``None`` for none.

        Returns
        -------
        global_rotations : Tensor, shape (..., 24, 3, 3)
        joints : Tensor, shape (..., 24, 3)
            Joint centres, metres.
        mounts : Tensor, shape (..., S, 3), or None
            Each site's mounting point on the body surface, metres (``None`` when ``sites``
            is).
        """

    def forward_kinematics(
        self, rotations: torch.Tensor, translation: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Global joint rotations ``(..., 24, 3, 3)`` and joint positions ``(..., 24, 3)``, m:
        :meth:`kinematics` without mounting points."""
        glob, joints, _ = self.kinematics(rotations, translation, None)
        return glob, joints

    def mount_points(
        self, rotations: torch.Tensor, translation: torch.Tensor, sites: SitePool
    ) -> torch.Tensor:
        """Positions of each site's mounting point on the body surface, shape (..., S, 3), m."""
        return self.kinematics(rotations, translation, sites)[2]

    def mount_rotations(self, sites: SitePool) -> torch.Tensor:
        """Sensor-to-segment rotation of each site, shape (S, 3, 3): the identity for joint and
        vertex sites.  Surface sites (``Site.surface``) need a body that defines the surface;
        this default refuses them."""
        if any(s.surface is not None for s in sites):
            from placement.core.errors import InputError

            raise InputError(
                f"{type(self).__name__} has no segment surfaces for surface sites; use the "
                f"built-in skeleton (body=None), or vertex sites on an SMPL body "
                f"(SMPLBody.surface_pool)"
            )
        return torch.eye(3, dtype=torch.float64).expand(len(sites), 3, 3)

    def forward_kinematics_cm(
        self, local: torch.Tensor, root: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """:meth:`forward_kinematics` in the component-major layout the metrics use:
        ``local`` (24, 3, 3, N) and ``root`` (3, N) -> global rotations (24, 3, 3, N) and
        joints (24, 3, N).  The default converts to and from :meth:`forward_kinematics`."""
        glob, joints = self.forward_kinematics(local.movedim(-1, 0), root.T)
        return glob.movedim(0, -1).contiguous(), joints.movedim(0, -1).contiguous()

    @property
    @abstractmethod
    def fingerprint(self) -> str:
        """A short string identifying the body (for cache keys)."""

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
    def forward_kinematics(
        self, rotations: torch.Tensor, translation: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Global joint rotations and joint positions.

        Parameters
        ----------
        rotations : Tensor, shape (..., 24, 3, 3)
            Local joint rotations.
        translation : Tensor, shape (..., 3)
            Root position, metres.

        Returns
        -------
        global_rotations : Tensor, shape (..., 24, 3, 3)
        joints : Tensor, shape (..., 24, 3)
            Joint centres, metres.
        """

    @abstractmethod
    def mount_points(
        self, rotations: torch.Tensor, translation: torch.Tensor, sites: SitePool
    ) -> torch.Tensor:
        """Positions of each site's mounting point on the body surface, shape (..., S, 3), m."""

    @property
    @abstractmethod
    def fingerprint(self) -> str:
        """A short string identifying the body (for cache keys)."""

r"""Outlier-robust mean of a stream of transforms: the cluster buffer (docs/method.md, section 4).

Each pushed transform joins the nearest cluster when its normalized distance to that cluster's
mean is below the clustering threshold, or opens a new cluster. Clusters are kept sorted by size
(largest first, stable on ties); the first one's mean is the output. Clusters not fed for
:math:`\tau\sqrt{\text{size}}` seconds expire, and when the two largest clusters' means come
closer than the threshold the second is dropped.
"""

from __future__ import annotations

import logging
import math

import numpy as np

from ._so3 import rotation_term, translation_term
from ._validation import check_positive, check_stamp
from .distances import normalized_distance
from .errors import InputError
from .mean import TransformMean, check_weight
from .transform import Transform

__all__ = ["Cluster", "ClusterBuffer"]

log = logging.getLogger(__name__)


class Cluster(TransformMean):
    """One cluster: a :class:`TransformMean` plus the stamp of its last push (seconds)."""

    __slots__ = ("_expiry", "_last")
    # a cluster is made with its first transform: its mean always exists
    _q: tuple[float, float, float, float]
    _t: tuple[float, float, float]

    def __init__(self, weight: float) -> None:
        super().__init__(weight)
        self._last = -math.inf
        self._expiry = math.inf

    @property
    def last_stamp(self) -> float:
        """Stamp (seconds) of the most recent push into this cluster."""
        return self._last


class ClusterBuffer:
    r"""Cluster buffer of transforms whose output is the mean of the largest cluster.

    Parameters
    ----------
    weight : float
        Forgetting factor of each cluster's mean, in (0, 1].
    time_threshold : float
        :math:`\tau` in seconds; a cluster whose last push is older than :math:`\tau\sqrt{size}`
        is dropped. ``<= 0`` disables expiry.
    clustering_threshold : float
        :math:`c` in (0, 1); values outside fall back to 0.5 as in the reference (with a warning).
    max_translation, max_rotation : float
        Scales of the normalized distance (metres, radians). The reference uses 2 m and
        :math:`2\pi`; with :math:`2\pi` rotation alone can never open a cluster (docs/method.md, section 4), which is
        why :meth:`hdtfusion.AlignerConfig.lab_default` uses :math:`\pi`.

    Examples
    --------
    >>> import hdtfusion as hf
    >>> buf = hf.ClusterBuffer(0.95, max_rotation=3.141592653589793)
    >>> near = hf.Transform.from_quaternion([0, 0, 0, 1], [0.01, 0, 0])
    >>> jump = hf.Transform.from_quaternion([0, 0, 0, 1], [5.0, 0, 0])
    >>> for k in range(3):
    ...     buf.push(near, stamp=0.1 * k)
    >>> buf.push(jump, stamp=0.3)
    >>> [c.size for c in buf.clusters], buf.mean.translation.round(6).tolist()
    ([3, 1], [0.01, 0.0, 0.0])
    """

    def __init__(
        self,
        weight: float,
        time_threshold: float = 10.0,
        clustering_threshold: float = 0.5,
        max_translation: float = 2.0,
        max_rotation: float = 2 * np.pi,
    ) -> None:
        check_weight(weight)
        self._w = float(weight)
        try:
            tau = float(time_threshold)
        except (TypeError, ValueError, OverflowError) as exc:
            raise InputError(f"Expected `time_threshold` to be seconds, got {time_threshold!r}.") from exc
        if math.isnan(tau):
            raise InputError("Expected `time_threshold` to be seconds, got NaN.")
        self._tau = tau
        try:
            c = float(clustering_threshold)
        except (TypeError, ValueError, OverflowError) as exc:
            raise InputError(f"Expected `clustering_threshold` to be a number, got {clustering_threshold!r}.") from exc
        if not 0.0 < c < 1.0:
            log.warning("clustering_threshold %r is outside (0, 1); using 0.5 as the reference does", c)
            c = 0.5
        self._c = c
        self._max_t = check_positive(max_translation, "max_translation")
        self._max_r = check_positive(max_rotation, "max_rotation")
        self._inv_t = 1.0 / self._max_t
        self._inv_r = 1.0 / self._max_r
        self._clusters: list[Cluster] = []

    # --- parameters -----------------------------------------------------------------------------
    @property
    def weight(self) -> float:
        """The weight ``w`` of the means."""
        return self._w

    @property
    def time_threshold(self) -> float:
        """Seconds after which a cluster's last push makes it stale."""
        return self._tau

    @property
    def clustering_threshold(self) -> float:
        """Normalised distance under which a transform joins a cluster."""
        return self._c

    @property
    def max_translation(self) -> float:
        """Translation (m) that counts as distance 1."""
        return self._max_t

    @property
    def max_rotation(self) -> float:
        """Rotation (rad) that counts as distance 1."""
        return self._max_r

    def distance(self, a: Transform, b: Transform) -> float:
        """Return the normalized distance the buffer decides with, for two transforms.

        A transform joins a cluster whose mean is at a distance under :attr:`clustering_threshold`.
        It equals :func:`hdtfusion.normalized_distance` with this buffer's :attr:`max_translation`
        and :attr:`max_rotation` (the same kernel, ``hdtfusion._so3.normalized``).

        Parameters
        ----------
        a, b : Transform
            The transforms.

        Returns
        -------
        float
            In ``[0, 1]``.
        """
        return normalized_distance(a, b, self._max_t, self._max_r)

    # --- state ----------------------------------------------------------------------------------
    @property
    def clusters(self) -> tuple[Cluster, ...]:
        """The clusters, largest first (the first one's mean is the output)."""
        return tuple(self._clusters)

    @property
    def mean(self) -> Transform | None:
        """Mean of the largest cluster, or None before the first push (or after all expired)."""
        return self._clusters[0].mean if self._clusters else None

    def push(self, transform: Transform, stamp: float) -> None:
        """Add a transform observed at ``stamp`` (float seconds; the buffer's only clock).

        Parameters
        ----------
        transform : Transform
            ``T_reference_moving`` of one frame.
        stamp : float
            Its time, seconds.
        """
        if not isinstance(transform, Transform):
            raise InputError(f"Expected an hdtfusion.Transform, got {type(transform).__name__}.")
        self.push_quat(transform.as_quat_tuple(), tuple(transform.translation.tolist()), check_stamp(stamp))

    @property
    def estimate(self) -> tuple[tuple[float, float, float, float], tuple[float, float, float]] | None:
        """The output as ``(quat_xyzw, translation)`` float tuples (no Transform built), or None."""
        return self._clusters[0].mean_quat if self._clusters else None

    @property
    def support(self) -> int:
        """The frames the output's cluster has taken (its size; 0 before the first push)."""
        return self._clusters[0]._size if self._clusters else 0

    def __len__(self) -> int:
        """Return the number of clusters."""
        return len(self._clusters)

    def push_quat(self, q: tuple[float, float, float, float], t: tuple[float, float, float], stamp: float) -> None:
        """Push a unit quaternion and a translation given as floats.

        :meth:`push` for a unit quaternion ``q`` (``(x, y, z, w)``, ``w >= 0``) and a translation
        ``t`` given as Python floats, unchecked: the fast path for values the caller computed.

        The cluster-buffer algorithm (docs/method.md, section 4): expire old clusters, join the
        nearest cluster when its normalized distance is below the threshold (else open one), keep
        the clusters sorted by size, and merge the runner-up into oblivion when it has come within
        the threshold of the first.

        Parameters
        ----------
        q : tuple of 4 float
            Unit quaternion ``(x, y, z, w)``, ``w >= 0``.
        t : tuple of 3 float
            Translation, metres.
        stamp : float
            Its time, seconds.
        """
        clusters = self._clusters
        # 2. time-based cleanup
        # (each cluster caches last_push + tau * sqrt(size), its expiry stamp; tau <= 0: never)
        expired = False
        for c in clusters:
            if stamp > c._expiry:
                clusters[:] = [c for c in clusters if stamp <= c._expiry]
                expired = True
                break
        # 3. first cluster
        if not clusters:
            self._new_cluster(q, t, stamp)
            return
        # 4. nearest cluster (first on ties). The rotation term is skipped when the translation term
        # alone already rules the cluster out (d = max(d_t, d_r) >= d_t).
        inv_t, inv_r = self._inv_t, self._inv_r
        best = -1
        best_d = math.inf
        for i, c in enumerate(clusters):
            dt = translation_term(t, c._t, inv_t)
            if dt >= best_d:
                continue
            dr = rotation_term(q, c._q, inv_r)
            d = dt if dt > dr else dr
            if d < best_d:
                best, best_d = i, d
        if best_d < self._c:
            c = clusters[best]
            c.push_quat(q, t)
            self._touch(c, stamp)
            # 5. stable sort by size: only the grown cluster can move, and only forwards
            while best > 0 and clusters[best - 1]._size < c._size:
                clusters[best - 1], clusters[best] = c, clusters[best - 1]
                best -= 1
        else:
            self._new_cluster(q, t, stamp)
            best = len(clusters) - 1
        # 6. distance-based cleanup of the runner-up. After the previous push the first two means
        # were >= c apart; unless clusters expired just now, they can only be closer if the
        # cluster that changed is one of them (a new cluster is >= c from every mean anyway).
        if len(clusters) >= 2 and (expired or (best <= 1 and clusters[best]._size > 1)):
            a, b = clusters[0], clusters[1]
            if max(translation_term(a._t, b._t, inv_t), rotation_term(a._q, b._q, inv_r)) < self._c:
                del clusters[1]

    def _new_cluster(self, q: tuple[float, float, float, float], t: tuple[float, float, float], stamp: float) -> None:
        c = Cluster(self._w)
        c.push_quat(q, t)
        self._touch(c, stamp)
        self._clusters.append(c)

    def _touch(self, c: Cluster, stamp: float) -> None:
        c._last = stamp
        c._expiry = stamp + self._tau * math.sqrt(c._size) if self._tau > 0 else math.inf

    def reset(self) -> None:
        """Forget every cluster."""
        self._clusters.clear()

    def __repr__(self) -> str:
        """Show the weight and the clusters' sizes."""
        sizes = [c.size for c in self._clusters]
        return f"ClusterBuffer(weight={self._w}, clusters={sizes})"

r"""The world frame from an AprilTag: detect the tag in a camera image and estimate its pose.

:func:`read_camera_info` reads the ROS ``camera_info`` YAML the ``camera_calibration`` package
writes (``image_width``, ``image_height``, ``camera_matrix``, ``distortion_model``,
``distortion_coefficients``). :func:`tag_pose` finds one AprilTag in an image with OpenCV's
AprilTag dictionaries (the ``tag`` extra: ``pip install hdtfusion[tag]``), refines its four corners
by the AprilTag method (edges fitted with lines), and solves the tag's pose from them: the planar square's closed form
(IPPE), refined by Levenberg-Marquardt on the reprojection error. The tag frame has its origin
at the tag's centre, :math:`x` to the right and :math:`y` up as the tag is printed, and
:math:`z` out of its face; its side ``size_m`` is the black square's edge. With the tag defining
``world``, the camera's static transform is :math:`T_{world,camera} = T_{camera,tag}^{-1}`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

import hdtfusion as hf
from hdtfusion.checks import check_positive
from hdtfusion.config import load_yaml
from hdtfusion.errors import ConfigError, InputError, require

__all__ = ["FAMILIES", "MIN_SIDE_PX", "CameraInfo", "TagPose", "read_camera_info", "tag_pose"]

#: The AprilTag families OpenCV knows, by their AprilTag names.
FAMILIES = {
    "tag16h5": "DICT_APRILTAG_16h5",
    "tag25h9": "DICT_APRILTAG_25h9",
    "tag36h10": "DICT_APRILTAG_36h10",
    "tag36h11": "DICT_APRILTAG_36h11",
}
#: Pixels: a tag whose shortest side in the image is shorter is too small to trust (under 4 px a
#: cell for a 36h11 tag; below about 20 px it cannot be decoded at all).
MIN_SIDE_PX = 30.0


@dataclass(frozen=True)
class CameraInfo:
    """A camera's intrinsics: ``K`` (3, 3), distortion coefficients, image size, distortion model."""

    K: np.ndarray
    distortion: np.ndarray
    width: int
    height: int
    model: str


@dataclass(frozen=True)
class TagPose:
    """What :func:`tag_pose` found.

    Attributes
    ----------
    T_camera_tag : Transform
        The tag in the camera's optical frame.
    reprojection_px : float
        RMS distance of the four corners from where the pose projects them, pixels.
    corners_px : ndarray, shape (4, 3)
        The refined corners in the image (top-left, top-right, bottom-right, bottom-left).
    side_px : float
        The tag's shortest side in the image, pixels.
    """

    T_camera_tag: hf.Transform
    reprojection_px: float
    corners_px: np.ndarray
    side_px: float


def read_camera_info(path: Any) -> CameraInfo:
    """Read a ROS ``camera_info`` YAML (as the ``camera_calibration`` package writes it).

    Parameters
    ----------
    path : str or os.PathLike
        The YAML file.

    Returns
    -------
    CameraInfo
        The intrinsics.

    Raises
    ------
    ConfigError
        A missing key (named, with the file) or a value of the wrong shape.
    """
    data = load_yaml(path, "camera_info")
    if not isinstance(data, dict):
        raise ConfigError("expected a mapping at the top level", path=str(path))

    def matrix(key: str, shape: tuple[int, ...]) -> np.ndarray:
        if key not in data:
            raise ConfigError("missing key", key=key, path=str(path))
        v = data[key]
        values = v.get("data") if isinstance(v, dict) else v
        try:
            a = np.asarray(values, dtype=float)
        except (TypeError, ValueError):
            raise ConfigError(f"expected numbers, got {values!r}", key=key, path=str(path)) from None
        if (shape and a.size != math.prod(shape)) or not np.isfinite(a).all():
            raise ConfigError(f"expected {math.prod(shape)} finite numbers, got {a.size}", key=key, path=str(path))
        return a.reshape(shape) if shape else a.ravel()

    K = matrix("camera_matrix", (3, 3))
    D = matrix("distortion_coefficients", ())
    size = []
    for key in ("image_width", "image_height"):
        v = data.get(key)
        if not isinstance(v, int) or isinstance(v, bool) or v <= 0:
            raise ConfigError(f"expected a positive whole number of pixels, got {v!r}", key=key, path=str(path))
        size.append(v)
    model = str(data.get("distortion_model", "plumb_bob"))
    if model not in ("plumb_bob", "rational_polynomial"):
        raise ConfigError(f"expected plumb_bob or rational_polynomial, got {model!r}", key="distortion_model")
    return CameraInfo(K, D, size[0], size[1], model)


def tag_pose(image: Any, camera: CameraInfo, *, family: str = "tag36h11", tag_id: int, size_m: float) -> TagPose:
    """Find the AprilTag ``tag_id`` in ``image`` and return its pose in the camera's frame.

    Parameters
    ----------
    image : str, os.PathLike or ndarray
        The image file (any format OpenCV reads), or the image as a grey or colour array.
    camera : CameraInfo
        The camera's intrinsics.
    family : str
        The tag family (one of :data:`FAMILIES`).
    tag_id : int
        The tag's id.
    size_m : float
        The black square's side, metres.

    Returns
    -------
    TagPose
        The pose and its reprojection error.

    Raises
    ------
    InputError
        An unknown family, an image that cannot be read or whose size is not the intrinsics',
        a tag not found, found more than once, or too small in the image.
    """
    cv2 = require("cv2", "tag", "detecting AprilTags")
    if family not in FAMILIES:
        raise InputError(f"Unknown tag family {family!r}; expected one of {sorted(FAMILIES)}.")
    if not isinstance(camera, CameraInfo):
        raise InputError(f"Expected a CameraInfo, got {type(camera).__name__}.")
    size_m = check_positive(size_m, "size_m")
    grey = _grey(cv2, image)
    if grey.shape != (camera.height, camera.width):
        raise InputError(
            f"The image is {grey.shape[1]}x{grey.shape[0]} px but the intrinsics are for "
            f"{camera.width}x{camera.height} px."
        )
    params = cv2.aruco.DetectorParameters()
    params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_APRILTAG
    params.minMarkerPerimeterRate = 0.01  # find small tags, to refuse them by name (MIN_SIDE_PX)
    detector = cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, FAMILIES[family])), params)
    corners, ids, _ = detector.detectMarkers(grey)
    found = [c.reshape(4, 2) for c, i in zip(corners, [] if ids is None else ids.ravel()) if int(i) == int(tag_id)]
    if not found:
        seen = [] if ids is None else sorted(int(i) for i in ids.ravel())
        raise InputError(
            f"No {family} tag {tag_id} in the image (tags found: {seen or 'none'}; a tag under about 20 px "
            "across cannot be decoded)."
        )
    if len(found) > 1:
        raise InputError(f"The {family} tag {tag_id} is in the image {len(found)} times: which one is world?")
    c = found[0].astype(np.float64)
    side = float(min(np.linalg.norm(c - np.roll(c, -1, axis=0), axis=1)))
    if side < MIN_SIDE_PX:
        raise InputError(f"The tag is {side:.0f} px across, too small to trust (at least {MIN_SIDE_PX:.0f} px).")
    h = size_m / 2
    obj = np.array([[-h, h, 0.0], [h, h, 0.0], [h, -h, 0.0], [-h, -h, 0.0]])
    ok, rvec, tvec = cv2.solvePnP(obj, c, camera.K, camera.distortion, flags=cv2.SOLVEPNP_IPPE_SQUARE)
    if not ok:
        raise InputError("The tag's pose could not be solved from its corners.")
    rvec, tvec = cv2.solvePnPRefineLM(obj, c, camera.K, camera.distortion, rvec, tvec)
    proj, _ = cv2.projectPoints(obj, rvec, tvec, camera.K, camera.distortion)
    err = float(np.sqrt(np.mean(np.sum((proj.reshape(4, 2) - c) ** 2, axis=1))))
    R, _ = cv2.Rodrigues(rvec)
    T = hf.Transform(R, tvec.ravel())
    return TagPose(T, err, c, side)


def _grey(cv2: Any, image: Any) -> np.ndarray:
    """Return the image as one 8-bit grey channel."""
    if isinstance(image, (str, Path)):
        img = cv2.imread(str(image), cv2.IMREAD_GRAYSCALE)
        if img is None:
            raise InputError(f"{image}: not an image OpenCV can read.")
        return img
    a = np.asarray(image)
    if a.ndim == 3 and a.shape[2] in (3, 4):
        a = cv2.cvtColor(a.astype(np.uint8), cv2.COLOR_BGR2GRAY if a.shape[2] == 3 else cv2.COLOR_BGRA2GRAY)
    if a.ndim != 2:
        raise InputError(f"Expected a grey or colour image, got an array of shape {a.shape}.")
    return a.astype(np.uint8)

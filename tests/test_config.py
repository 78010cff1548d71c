import math
import textwrap

import pytest

import hdtfusion as hf
from hdtfusion.joints import LAB_ROTATION_IDS


def test_presets():
    o = hf.AlignerConfig.original()
    assert o.max_rotation == pytest.approx(2 * math.pi) and o.pairing == "latest"
    assert (o.weight, o.time_threshold, o.clustering_threshold, o.max_translation) == (0.95, 10.0, 0.5, 2.0)
    assert tuple(o.rotation_ids["kinect"]) == LAB_ROTATION_IDS["kinect"]
    d = hf.AlignerConfig.lab_default()
    assert d.max_rotation == pytest.approx(math.pi) and d.rotation_ids == o.rotation_ids


def test_names_and_ids_are_interchangeable():
    cfg = hf.AlignerConfig(
        rotation_ids={"kinect": ["Pelvis", "ShoulderRight", "SHOULDER_LEFT"], "xsens": ["Hips", "RightUpperArm", 13]},
        translation_ids={"kinect": [0], "xsens": ["Pelvis"]},
    )
    assert cfg.rotation_ids == {"kinect": (0, 12, 5), "xsens": (1, 9, 13)}


@pytest.mark.parametrize(
    ("kwargs", "key", "match"),
    [
        ({"weight": 0}, "weight", r"\(0.0, 1.0\]"),
        ({"weight": "x"}, "weight", "number"),
        ({"rotation_ids": {"kinect": [0, 1, 2]}}, "rotation_ids.xsens", "missing"),
        ({"rotation_ids": {"kinect": [0, 1, 2], "xsens": [1, 2]}}, "rotation_ids", "pairwise"),
        (
            {"rotation_ids": {"kinect": [0, 1, 99], "xsens": [1, 2, 3]}},
            "rotation_ids.kinect",
            "Unknown kinect joint id 99",
        ),
        ({"rotation_ids": {"kinect": [0, 1], "xsens": [1, 2]}}, "rotation_ids", "at least 3"),
        ({"pairing": "closest"}, "pairing", "nearest"),
        ({"max_skew": -1}, "max_skew", ">= 0"),
        (
            {"translation_ids": {"kinect": ["Tail"], "xsens": [1]}},
            "translation_ids.kinect",
            "Unknown kinect joint name",
        ),
    ],
)
def test_bad_config_names_the_key(kwargs, key, match):
    with pytest.raises(hf.ConfigError, match=match) as info:
        hf.AlignerConfig(**kwargs)
    assert info.value.key == key
    assert f"at key '{key}'" in str(info.value)


def test_reads_the_reference_marker_ids_layout(tmp_path):
    entries = "\n".join(
        f"    rm{i:02d}:\n      kinect_id: {k}\n      xsens_id: {x}"
        for i, (k, x) in enumerate(zip(LAB_ROTATION_IDS["kinect"], LAB_ROTATION_IDS["xsens"]))
    )
    names = ", ".join(f"'rm{i:02d}'" for i in range(13))
    body = f"translation_markers: ['tm00']\ntm00:\n  kinect_id: 0\n  xsens_id: 1\nrotation_markers: [{names}]\n"
    body += textwrap.dedent(entries.replace("    ", "", 0))
    wrapped = "/**:\n  ros__parameters:\n" + textwrap.indent(body, "    ")
    for text in (wrapped, textwrap.dedent(textwrap.indent(body, ""))):
        p = tmp_path / "marker_ids.yaml"
        p.write_text(text.replace("\n    rm", "\nrm").replace("\n      ", "\n  ") if text is not wrapped else text)
        cfg = hf.AlignerConfig.from_yaml(p)
        assert cfg.rotation_ids == hf.AlignerConfig.original().rotation_ids
        assert cfg.translation_ids == {"kinect": (0,), "xsens": (1,)}
        assert cfg.max_rotation == pytest.approx(2 * math.pi)  # the reference's values


def test_own_layout_round_trip(tmp_path):
    cfg = hf.AlignerConfig(weight=0.9, max_skew=0.02, detect_flips=True)
    p = tmp_path / "c.yaml"
    cfg.to_yaml(p)
    assert hf.AlignerConfig.from_yaml(p) == cfg


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("weight: 0.9\nwieght: 0.8\n", "unknown key.*at key 'wieght'"),
        ("/**:\n  ros__parameters:\n    rotation_markers: []\n", "missing key.*ros__parameters.translation_markers"),
        ("rotation_markers: [a]\ntranslation_markers: [b]\nb: {kinect_id: 0, xsens_id: 1}\n", "'a' is listed"),
        ("rotation_ids: [1, 2]\n", "expected a mapping.*rotation_ids"),
        ("[1, 2", "not valid YAML"),
    ],
)
def test_bad_files_name_the_key_and_the_file(tmp_path, text, match):
    p = tmp_path / "bad.yaml"
    p.write_text(text)
    with pytest.raises(hf.ConfigError, match=match) as info:
        hf.AlignerConfig.from_yaml(p)
    assert str(p) in str(info.value)


def test_missing_file():
    with pytest.raises(hf.ConfigError, match="cannot read"):
        hf.AlignerConfig.from_yaml("/nonexistent/x.yaml")


def test_an_empty_config_file_says_it_is_empty(tmp_path):
    path = tmp_path / "empty.yaml"
    path.write_text("")
    with pytest.raises(hf.ConfigError, match="got an empty file") as info:
        hf.AlignerConfig.from_yaml(path)
    assert "NoneType" not in str(info.value)

"""Fuzzing the USD reader: mutated scene texts and attribute values either load or raise a VrwarpError.

Never another exception, never a hang. The mutations start from scenes/silicon.usda: lines
dropped or duplicated, characters flipped, numbers replaced by NaN, huge values, wrong types
or wrong array lengths, relationship targets broken.
"""

import os
import random
import re
import warnings
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import vrwarp as vr

pytest.importorskip("pxr")

ROOT = Path(__file__).resolve().parents[1]
BASE = (ROOT / "scenes" / "silicon.usda").read_text()
LINES = BASE.splitlines()
EXAMPLES = int(os.environ.get("VRWARP_FUZZ_EXAMPLES", "0") or 0) or 60
NUMBER = re.compile(r"(?<![\w.])-?\d+(?:\.\d+)?(?:e-?\d+)?")
JUNK_VALUES = ["nan", "inf", "-inf", "1e39", "-1e300", "0", "-1", '"text"', "(1, 2)", "[]", "[1, 2, 3, 4, 5]",
               "@missing.npy@", "</Nowhere>", "true", "1e-45"]


def _mutate(rng: random.Random) -> str:
    lines = list(LINES)
    for _ in range(rng.randint(1, 4)):
        op = rng.choice(["drop", "dup", "number", "char", "value", "target"])
        i = rng.randrange(len(lines))
        line = lines[i]
        if op == "drop":
            del lines[i]
        elif op == "dup":
            lines.insert(i, line)
        elif op == "number":
            nums = list(NUMBER.finditer(line))
            if nums:
                m = rng.choice(nums)
                lines[i] = line[:m.start()] + rng.choice(JUNK_VALUES) + line[m.end():]
        elif op == "char" and line:
            j = rng.randrange(len(line))
            lines[i] = line[:j] + rng.choice("{}()[]\"@<>=,;#x0 ") + line[j + 1:]
        elif op == "value" and "=" in line:
            lines[i] = line.split("=", 1)[0] + "= " + rng.choice(JUNK_VALUES)
        elif op == "target" and "</" in line:
            lines[i] = re.sub(r"</[^>]*>", "</World/Nothing>", line)
    return "\n".join(lines) + "\n"


@pytest.fixture(scope="module")
def scene_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("fuzz_usd")
    (d / "data").symlink_to(ROOT / "scenes" / "data")  # the relative asset path still resolves
    return d


@settings(max_examples=EXAMPLES, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(seed=st.integers(0, 2**32 - 1))
def test_mutated_scene_loads_or_raises_a_vrwarp_error(scene_dir, seed):
    path = scene_dir / f"m{seed % 7}.usda"
    path.write_text(_mutate(random.Random(seed)))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            scene, rs = vr.load_usd(path)
        except vr.VrwarpError:
            return
    assert isinstance(scene, vr.Scene) and isinstance(rs, vr.RenderSettings)
    # a scene the reader accepted must render to a valid image
    small = vr.RenderSettings(width=6, height=5, samples_per_ray=8, precision=rs.precision,
                              compositing=rs.compositing, early_termination=rs.early_termination,
                              background=rs.background)
    try:
        img = vr.render(scene, small)
    except vr.VrwarpError:
        return
    assert np.all(np.isfinite(img)) and np.all(img[..., :3] >= 0)
    assert np.all((img[..., 3] >= 0) & (img[..., 3] <= 1))


@pytest.mark.parametrize("text,match", [
    ("#usda 1.0\ndef Xform \"A\" {\n", "parse|open|read"),
    ("not a usd file at all", "parse|open|read"),
    ("", "volume|camera|parse|open"),
])
def test_unparsable_or_empty_files_give_one_error(scene_dir, text, match):
    path = scene_dir / "bad.usda"
    path.write_text(text)
    with pytest.raises(vr.VrwarpError, match=f"(?i){match}"):
        vr.load_usd(path)


@pytest.mark.parametrize("edit", [
    ("float inputs:colorTemperature = 5600", "float inputs:colorTemperature = nan"),  # crashed USD's blackbody table
    ("startTimeCode = 1", "startTimeCode = inf"),
    ("uniform int2 resolution = (250, 250)", "uniform int2 resolution = (250, 99999999999)"),
    ("float xformOp:rotateX = -10", 'float xformOp:rotateX = "ten"'),
])
def test_found_by_the_fuzzer(scene_dir, edit):
    """Mutations the fuzzer found that escaped as a crash or a foreign exception: now one SceneFileError."""
    old, new = edit
    assert old in BASE
    path = scene_dir / "found.usda"
    path.write_text(BASE.replace(old, new))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            vr.load_usd(path)
        except vr.VrwarpError:
            pass

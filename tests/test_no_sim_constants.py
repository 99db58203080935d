"""Nothing of the simulator in the controller: the control code neither
imports ``fakes`` nor copies the simulator's noise, reach or speed
constants (they are estimated from the demonstrations instead,
khepera/app/calibration.py)."""

from __future__ import annotations

import ast
from pathlib import Path

from fakes import person, sensors, world

ROOT = Path(__file__).resolve().parent.parent

#: The simulator's constants the controller must not know: the IR noise,
#: the hands' reach and the wheels' speed. (Numbers as common as 0.5 or
#: 1.0, e.g. the person's reaction 0.5-1 s, are left out: they appear in
#: any code for other reasons.)
SIMULATOR_CONSTANTS = {
    "IR noise counts": sensors.IR_NOISE_COUNTS,
    "IR noise fraction": sensors.IR_NOISE_FRACTION,
    "ambient noise fraction": sensors.AMBIENT_NOISE_FRACTION,
    "hands' reach": world.REACH,
    "corner distance": person.CORNER_MM,
    "hand radius": person.HAND_RADIUS,
    "mm per pulse": world.MM_PER_PULSE,
    "wheel base": world.WHEEL_BASE,
    "speed unit period": world.SPEED_UNIT_PERIOD,
    "sensor refresh": world.SENSOR_REFRESH,
}

#: The ground-truth judge of the benchmark lives beside the controller
#: until it moves to the benchmark (issue 22, item 2); it is no part of
#: what drives, and judging from the simulator is its job.
JUDGE = {"Judge", "region_skill", "_free_cylinder"}


def control_modules() -> list[Path]:
    """The controller's source: the module, or the package it becomes, and
    the calibration it reads."""
    found = [ROOT / "khepera/app/control.py", ROOT / "khepera/app/calibration.py"]
    found += sorted((ROOT / "khepera/app/control").glob("*.py"))
    return [p for p in found if p.exists()]


def _outside_the_judge(tree: ast.Module):
    for node in tree.body:
        if isinstance(node, (ast.ClassDef, ast.FunctionDef)) and node.name in JUDGE:
            continue
        yield from ast.walk(node)


def test_the_control_modules_exist():
    names = {p.name for p in control_modules()}
    assert "calibration.py" in names and ({"control.py", "__init__.py"} & names)


def test_the_controller_does_not_import_the_simulator():
    for path in control_modules():
        for node in _outside_the_judge(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                modules = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom):
                modules = [node.module or ""]
            else:
                continue
            assert not any(m == "fakes" or m.startswith("fakes.") for m in modules), \
                f"{path.relative_to(ROOT)}:{node.lineno} imports {modules}"


def test_no_constant_of_the_simulator_is_written_into_the_controller():
    assert all(type(v) is float for v in SIMULATOR_CONSTANTS.values())  # every one is checked
    floats = {value: name for name, value in SIMULATOR_CONSTANTS.items()}
    for path in control_modules():
        for node in _outside_the_judge(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Constant) and type(node.value) is float:
                assert node.value not in floats, \
                    (f"{path.relative_to(ROOT)}:{node.lineno}: {node.value!r} is the "
                     f"simulator's {floats[node.value]}")

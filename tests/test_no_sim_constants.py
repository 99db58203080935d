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

PACKAGE = ROOT / "khepera/app/control"
CALIBRATION = ROOT / "khepera/app/calibration.py"


def control_modules() -> list[Path]:
    """The controller's source: every module of the package and the
    calibration it reads."""
    return sorted(PACKAGE.glob("*.py")) + [CALIBRATION]


def test_every_control_module_is_checked():
    modules = control_modules()
    assert CALIBRATION.exists() and (PACKAGE / "__init__.py") in modules
    assert {"driver.py", "noise.py", "rules.py", "training.py"} <= {p.name for p in modules}
    assert not (ROOT / "khepera/app/control.py").exists()  # no second copy beside the package


def test_the_controller_does_not_import_the_simulator():
    for path in control_modules():
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                modules = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom):
                modules = [node.module or ""]
            else:
                continue
            assert not any(m == "fakes" or m.startswith("fakes.") for m in modules), (
                f"{path.relative_to(ROOT)}:{node.lineno} imports {modules}"
            )


def test_no_constant_of_the_simulator_is_written_into_the_controller():
    assert all(type(v) is float for v in SIMULATOR_CONSTANTS.values())  # every one is checked
    floats = {value: name for name, value in SIMULATOR_CONSTANTS.items()}
    for path in control_modules():
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Constant) and type(node.value) is float:
                assert node.value not in floats, (
                    f"{path.relative_to(ROOT)}:{node.lineno}: {node.value!r} is the "
                    f"simulator's {floats[node.value]}"
                )

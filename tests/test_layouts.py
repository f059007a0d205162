"""The named layouts (vbpsmc_gym.layouts) and the loud extension points built on them."""

from __future__ import annotations

import numpy as np
import pytest

from vbpsmc_gym import layouts
from vbpsmc_gym.servos import SERVOS, PIDConfig, Servo
from vbpsmc_gym.servos.kernels import step_rows


def test_rows_number_their_fields_in_order() -> None:
    for table in (layouts.PARAM, layouts.STATE, layouts.OUT, layouts.STATS, layouts.CTX,
                  layouts.CFG, layouts.INDEX, layouts.LIMIT, layouts.LAW):  # fmt: skip
        assert list(table) == list(range(len(table)))
        assert len(set(table._fields)) == len(table)


def test_offsets_lay_fields_end_to_end() -> None:
    slices, total = layouts.offsets([("a", 2), ("b", 0), ("c", 3)])
    assert slices == {"a": slice(0, 2), "b": slice(2, 2), "c": slice(2, 5)} and total == 5
    with pytest.raises(ValueError, match="negative"):
        layouts.offsets([("a", -1)])


def test_record_layout_follows_the_dimensions() -> None:
    slices, width = layouts.record_slices(3, 4)
    assert slices["command"] == slice(4, 7) and slices["torque"] == slice(13, 17)
    assert slices["contact_force"] == slice(17, 18) and width == 18
    assert layouts.record_offsets(3, 4) == [0, 2, 4, 7, 10, 13, 17, 18]


def test_the_registry_and_the_compiled_law_ids_agree() -> None:
    assert tuple(SERVOS) == layouts.LAW._fields
    for name, cls in SERVOS.items():
        assert cls.law == getattr(layouts.LAW, name) and cls.name == name


def test_an_unknown_law_id_raises_instead_of_running_another_law() -> None:
    class Unknown(Servo):
        Config = PIDConfig
        law = len(layouts.LAW)  # no compiled kernel has this id

    servo = Unknown()
    servo.reset(np.zeros(2))
    with pytest.raises(ValueError, match="unknown servo law id"):
        servo.step(np.ones(2), np.zeros(2))
    prm = np.ones((len(layouts.PARAM), 2))
    st, out = np.zeros((1, 4, 2)), np.zeros((1, 4, 2))
    with pytest.raises(ValueError, match="unknown servo law id"):
        step_rows(-1, False, prm, st, np.ones((1, 2)), np.zeros((1, 2)), out)

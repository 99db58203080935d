"""Fault injection: the spec language, and every fault seen on the wire as
specified, at the specified times, reproducibly for a seed."""

from __future__ import annotations

import pytest
import serial
from hypothesis import given, strategies as st

from khepera import register_sim_scheme

register_sim_scheme()  # sim:// URLs opened with serial.serial_for_url directly
from khepera.errors import ConfigError
from khepera.protocol import BITS_PER_BYTE
from fakes.faults import FaultSpec, FaultSpecError, parse_faults
from fakes.firmware import DEFAULT_BANNER
from fakes.simulator import DEFAULT_LATENCY

N_REPLY = b"n,40,35,50,45,30,40,25,35\r\n"
BYTE = BITS_PER_BYTE / 38400
EXCHANGE = (2 + len(N_REPLY)) * BYTE + DEFAULT_LATENCY  # one N, request to last byte


def port_with(faults: str, seed: int = 0, timeout: float = 0.05):
    return serial.serial_for_url(
        f"sim://?arena=none&realtime=0&seed={seed}&faults={faults}", baudrate=38400, timeout=timeout
    )


def burst(port, count: int = 200) -> bytes:
    port.write(b"N\r" * count)
    data = b""
    while chunk := port.read(4096):
        data += chunk
    return data


def is_subsequence(short: bytes, long: bytes) -> bool:
    remaining = iter(long)
    return all(byte in remaining for byte in short)


CLEAN = N_REPLY * 200


# -- the spec -----------------------------------------------------------------


def test_full_spec_parses():
    spec = parse_faults(
        "drop=0.01,corrupt=0.001,noise=0.002,late=0.01:0.3,stall=2@10,reset@30,disconnect@60"
    )
    assert spec == FaultSpec(
        drop=0.01,
        corrupt=0.001,
        noise=0.002,
        late=(0.01, 0.3),
        stalls=((10.0, 2.0),),
        resets=(30.0,),
        disconnect=60.0,
    )


def test_empty_spec_is_no_faults():
    assert parse_faults("") == parse_faults(None) == FaultSpec()
    assert not FaultSpec().any


probability = st.floats(0, 1, allow_nan=False).map(lambda p: round(p, 4))
seconds = st.floats(0, 1000, allow_nan=False).map(lambda s: round(s, 3))


@given(
    st.builds(
        FaultSpec,
        drop=probability,
        corrupt=probability,
        noise=probability,
        late=st.tuples(probability, seconds),
        stalls=st.lists(st.tuples(seconds, seconds), max_size=3).map(lambda x: tuple(sorted(x))),
        resets=st.lists(seconds, max_size=3).map(lambda x: tuple(sorted(x))),
        disconnect=st.none() | seconds,
    )
)
def test_spec_text_round_trips(spec):
    if spec.late[0] == 0:
        spec = FaultSpec(**{**spec.__dict__, "late": (0.0, 0.0)})
    assert parse_faults(str(spec)) == spec


@pytest.mark.parametrize(
    "text, message",
    [
        ("drop=1.5", "probability '1.5' must be between 0 and 1"),
        ("drop=lots", "probability 'lots' is not a number"),
        ("late=0.1", "needs a probability and a delay"),
        ("stall=2", "needs a duration and a time"),
        ("reset@-1", "time '-1' must be a finite number >= 0"),
        ("drop=0.1,drop=0.2", "'drop' is given twice"),
        ("explode@3", "the known faults are drop=P"),
        ("reset=3", "is not understood"),
    ],
)
def test_bad_specs_name_the_item_and_the_problem(text, message):
    with pytest.raises(FaultSpecError, match=message) as caught:
        parse_faults(text)
    assert isinstance(caught.value, ValueError) and isinstance(caught.value, ConfigError)


# -- byte faults ----------------------------------------------------------------


def test_drop_loses_bytes_and_only_loses_bytes():
    data = burst(port_with("drop=0.1", seed=5))
    assert is_subsequence(data, CLEAN)
    lost = len(CLEAN) - len(data)
    assert 0.08 * len(CLEAN) < lost < 0.12 * len(CLEAN)


def test_corrupt_changes_digits_only():
    data = burst(port_with("corrupt=0.05", seed=5))
    assert len(data) == len(CLEAN)
    changed = [i for i, (a, b) in enumerate(zip(CLEAN, data)) if a != b]
    digits = sum(chr(b).isdigit() for b in CLEAN)
    assert 0.03 * digits < len(changed) < 0.07 * digits
    assert all(chr(CLEAN[i]).isdigit() and chr(data[i]).isdigit() for i in changed)


def test_noise_injects_bytes_between_the_robots_bytes():
    data = burst(port_with("noise=0.05", seed=5))
    assert is_subsequence(CLEAN, data)
    extra = len(data) - len(CLEAN)
    assert 0.03 * len(CLEAN) < extra < 0.07 * len(CLEAN)


@pytest.mark.parametrize(
    "faults",
    ["drop=0.05", "corrupt=0.05", "noise=0.05", "drop=0.02,corrupt=0.02,noise=0.02,late=0.2:0.1"],
)
def test_byte_faults_are_reproducible_for_a_seed(faults):
    assert burst(port_with(faults, seed=9)) == burst(port_with(faults, seed=9))
    assert burst(port_with(faults, seed=9)) != burst(port_with(faults, seed=10))


def test_one_fault_does_not_shift_the_draws_of_another():
    alone = burst(port_with("corrupt=0.05", seed=3))
    with_late = burst(port_with("corrupt=0.05,late=0.5:0.01", seed=3))
    assert alone == with_late


# -- timing faults --------------------------------------------------------------


def exchange_time(port) -> float:
    start = port.clock.now()
    port.write(b"N\r")
    line = b""
    while not line.endswith(b"\r\n"):
        chunk = port.read(1)
        assert chunk, "no reply"
        line += chunk
    assert line == N_REPLY
    return port.clock.now() - start


def test_late_holds_every_reply_back_by_the_delay():
    port = port_with("late=1:0.3", timeout=1.0)
    for _ in range(5):
        assert exchange_time(port) == pytest.approx(EXCHANGE + 0.3)


def test_late_strikes_some_replies_at_seeded_choices():
    def delays(seed):
        port = port_with("late=0.5:0.3", seed=seed, timeout=1.0)
        return [round(exchange_time(port) - EXCHANGE, 9) for _ in range(40)]

    first = delays(1)
    assert set(first) == {0.0, 0.3}
    assert 8 < first.count(0.3) < 32
    assert delays(1) == first and delays(2) != first


def test_stall_holds_commands_until_it_is_over():
    port = port_with("stall=2@1", timeout=5.0)
    assert exchange_time(port) == pytest.approx(EXCHANGE)  # before the stall
    port.clock.advance_to(1.5)
    port.write(b"N\r")
    line = b""
    while len(line) < len(N_REPLY):
        line += port.read(len(N_REPLY) - len(line))
    assert line == N_REPLY
    assert port.clock.now() == pytest.approx(3.0 + DEFAULT_LATENCY + len(N_REPLY) * BYTE)
    port.clock.advance_to(4.0)
    assert exchange_time(port) == pytest.approx(EXCHANGE)  # after the stall


def test_stall_freezes_a_reply_in_mid_transmission():
    port = port_with("stall=2@1", timeout=5.0)
    sent = 1.0 - 2 * BYTE - DEFAULT_LATENCY - 10.5 * BYTE  # 10 bytes out when it strikes
    port.clock.advance_to(sent)
    port.write(b"N\r")
    assert port.read(10) == N_REPLY[:10]
    assert port.read(len(N_REPLY) - 10) == N_REPLY[10:]
    assert port.clock.now() - sent == pytest.approx(EXCHANGE + 2.0)


def test_reset_puts_the_banner_on_the_wire_and_stops_the_motors():
    port = port_with("reset@1", timeout=0.05)
    port.write(b"D,10,10\r")
    assert port.read(3) == b"d\r\n"
    port.clock.advance_to(0.9)
    port.write(b"H\r")
    assert port.read(100).startswith(b"h,8")
    port.clock.advance_to(1.0)
    banner = DEFAULT_BANNER.encode() + b"\r\n"
    assert port.read(len(banner)) == banner
    assert port.clock.now() == pytest.approx(1.0 + len(banner) * BYTE)
    port.clock.sleep(1.0)
    port.write(b"H\rE\r")
    assert port.read(100) == b"h,0,0\r\ne,0,0\r\n"
    assert port.simulator.firmware.speeds == (0.0, 0.0)


def test_reset_loses_the_reply_it_interrupts():
    port = port_with("reset@1", timeout=0.05)
    port.clock.advance_to(1.0 - 2 * BYTE - DEFAULT_LATENCY - 5.5 * BYTE)
    port.write(b"N\r")
    assert port.read(500) == N_REPLY[:5] + DEFAULT_BANNER.encode() + b"\r\n"


def test_disconnect_makes_every_io_raise_from_its_time_on():
    port = port_with("disconnect@1", timeout=0.5)
    assert exchange_time(port) == pytest.approx(EXCHANGE)
    port.clock.advance_to(0.9)
    with pytest.raises(serial.SerialException, match="disconnected at 1 s"):
        port.read(1)  # the wait runs into the disconnect
    assert port.clock.now() == pytest.approx(1.0)
    for io in (
        lambda: port.write(b"N\r"),
        lambda: port.in_waiting,
        lambda: port.read(1),
        port.reset_input_buffer,
    ):
        with pytest.raises(serial.SerialException):
            io()


def test_several_resets_each_strike():
    port = port_with("reset@1,reset@2.5", timeout=0.05)
    port.clock.advance_to(3.0)
    banner = DEFAULT_BANNER.encode() + b"\r\n"
    assert port.read(1000) == banner * 2
    assert port.simulator.stats["resets"] == 2

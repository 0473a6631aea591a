"""Blobs, the controller, rollout, simulate and convert against the CLI: same fields, same
bits, same bytes, and clear errors."""

from __future__ import annotations

import json
import struct

import numpy as np
import pytest
import torch

import tfstl

H32 = "weights/coverage-h32.tfw"
H128 = "weights/coverage-h128-cnn.tfw"


def f32(s: str) -> int:
    """The bits of a float32 the CLI printed (shortest round-trip decimal)."""
    return struct.unpack("<I", struct.pack("<f", float(s)))[0]


def bits(v) -> int:
    return struct.unpack("<I", struct.pack("<f", v))[0]


def read_rollout_csv(text: str):
    lines = text.strip().splitlines()
    assert lines[0] == "t,x,y,psi,V,a,delta"
    states, controls = [], []
    for line in lines[1:-1]:
        f = line.split(",")
        states.append([f32(v) for v in f[1:5]])
        if f[5]:
            controls.append([f32(v) for v in f[5:7]])
    assert lines[-1].startswith("rho,")
    return states, controls, f32(lines[-1][4:])


def test_blob_info_is_inspect_json(cli, repo):
    b = tfstl.Blob.load(repo / H32)
    want = cli.json(["inspect", "--json", str(repo / H32)])
    assert b.info() == want
    assert b.info(samples=16) == cli.json(["inspect", "--json", "--samples", "16", str(repo / H32)])
    assert len(b) == (repo / H32).stat().st_size
    assert b.to_bytes() == (repo / H32).read_bytes()
    assert b.horizon == 55 and b.env_names == ["x_cov"]
    assert b.signals == ["d_cov", "d_goal", "d_obs", "V"]
    again = tfstl.Blob.from_bytes(b.to_bytes())
    assert again.path is None and again.info()["file"] == "<bytes>"


def test_bad_blobs_raise_value_error_with_the_cli_message(cli, repo, tmp_path):
    raw = (repo / H32).read_bytes()
    cases = {
        "truncated": raw[:-10],
        "crc": raw[:-1] + bytes([raw[-1] ^ 1]),
        "trailing": raw + b"\0\0",
        "empty": b"",
        "magic": b"XXXX" + raw[4:],
    }
    for name, data in cases.items():
        p = tmp_path / f"{name}.tfw"
        p.write_bytes(data)
        r = cli.run(["inspect", str(p)], ok=False)
        assert r.returncode == 2
        with pytest.raises(ValueError) as e:
            tfstl.Blob.load(p)
        assert r.stderr.strip() == f"error: {e.value}", name
        with pytest.raises(ValueError):
            tfstl.Blob.from_bytes(data)
    with pytest.raises(FileNotFoundError):
        tfstl.Blob.load(tmp_path / "missing.tfw")


@pytest.mark.parametrize(
    "weights,strategy,seed,x0,x_cov",
    [
        (H32, "tf", 0, (0.0, 0.0, 0.0, 1.0), 5.0),
        (H32, "tfstar3", 3, (0.5, -0.2, 1.2, 0.8), 7.5),
        (H32, "tfstar1", 11, (0.0, 0.5, 1.5707964, 0.0), 11.0),
        (H32, "open-loop", 0, (1.0, 1.0, 0.7, 2.0), 4.0),
        (H128, "tf", 0, (0.0, 0.0, 0.0, 1.0), 5.0),
    ],
)
def test_controller_bits_equal_rollout(cli, repo, weights, strategy, seed, x0, x_cov):
    out = cli.run(
        [
            "rollout", "--weights", weights, "--x0", ",".join(repr(v) for v in x0),
            "--env", f"x_cov={x_cov!r}", "--strategy", strategy, "--seed", str(seed),
            "--disturbance", "seed=4",
        ]
    ).stdout
    states, controls, rho = read_rollout_csv(out)
    blob = tfstl.Blob.load(repo / weights)
    ctl = tfstl.Controller(blob, strategy=strategy, seed=seed)
    assert ctl.strategy == strategy and ctl.horizon == blob.horizon
    ctl.reset({"x_cov": x_cov}, x0)
    adapted = 0
    for t, (s, u_want) in enumerate(zip(states, controls)):
        x = [struct.unpack("<f", struct.pack("<I", b))[0] for b in s]
        u, rep = ctl.step(x)
        assert [bits(u[0]), bits(u[1])] == u_want, f"step {t}"
        assert rep.t == t
        adapted += rep.adapted
        if strategy.startswith("tfstar"):
            assert rep.rho_before is not None and rep.steps <= int(strategy[6:])
        else:
            assert rep.rho_before is None and not rep.adapted
    if strategy.startswith("tfstar"):
        assert adapted > 0
    with pytest.raises(RuntimeError, match="episode horizon reached"):
        ctl.step(x)
    # The library's rollout gives the CLI's rows too.
    got = tfstl.rollout(
        repo / weights, x0, {"x_cov": x_cov}, strategy=strategy, seed=seed, disturbance=4
    )
    assert [[bits(v) for v in row] for row in got["states"].tolist()] == states
    assert [[bits(v) for v in row] for row in got["controls"].tolist()] == controls
    assert bits(got["rho"]) == rho


def test_closed_loop_in_python_reproduces_the_cli(cli, repo):
    """Controller + Blob.plant_step, zero disturbance: the CLI's trajectory, bit for bit."""
    states, controls, _ = read_rollout_csv(
        cli.run(["rollout", "--weights", H32, "--x0", "0,0,0,1", "--env", "x_cov=6",
                 "--strategy", "tfstar3", "--seed", "2"]).stdout
    )
    blob = tfstl.Blob.load(repo / H32)
    ctl = tfstl.Controller(blob, "tfstar3", seed=2)
    ctl.reset([6.0], (0, 0, 0, 1))
    x = (0.0, 0.0, 0.0, 1.0)
    traj = [x]
    for _ in range(blob.horizon):
        u, _ = ctl.step(x)
        x = blob.plant_step(x, u)
        traj.append(x)
    assert [[bits(v) for v in s] for s in traj] == states


def test_controller_errors(repo):
    blob = tfstl.Blob.load(repo / H32)
    with pytest.raises(ValueError, match="strategy"):
        tfstl.Controller(blob, strategy="tfstar0")
    ctl = tfstl.Controller(blob, "tfstar3")
    with pytest.raises(RuntimeError, match="before reset"):
        ctl.step([0, 0, 0, 1])
    with pytest.raises(ValueError, match="unknown parameter `nope`"):
        ctl.reset({"nope": 1.0}, (0, 0, 0, 1))
    with pytest.raises(ValueError, match="1 parameter"):
        ctl.reset([1.0, 2.0], (0, 0, 0, 1))
    with pytest.raises(ValueError, match="x0: expected 4 numbers"):
        ctl.reset([5.0], (0, 0, 0))
    with pytest.raises(ValueError, match="cannot start the episode: initial state"):
        ctl.reset([5.0], (0, 0, float("nan"), 1))
    with pytest.raises(ValueError, match="image: this blob's encoder is an MLP"):
        ctl.reset([5.0], (0, 0, 0, 1), image=np.zeros((4, 64, 64), np.uint8))
    with pytest.raises(ValueError, match="initial state"):
        ctl.reset([5.0], (0, 0, 0, 99.0))  # V outside [0, 5]
    ctl.reset([5.0], (0, 0, 0, 1))
    u0, _ = ctl.step([0, 0, 0, 1])
    with pytest.raises(ValueError, match="step 1: bad state"):
        ctl.step([0, 0, float("inf"), 1])
    # A rejected state leaves the controller as it was: the next step equals a fresh run's.
    u1, _ = ctl.step([0.1, 0.2, 0.0, 1.0])
    fresh = tfstl.Controller(blob, "tfstar3")
    fresh.reset([5.0], (0, 0, 0, 1))
    assert fresh.step([0, 0, 0, 1])[0] == u0
    assert fresh.step([0.1, 0.2, 0.0, 1.0])[0] == u1


def test_cnn_image_input(repo):
    blob = tfstl.Blob.load(repo / H128)
    ctl = tfstl.Controller(blob, "tf")
    with pytest.raises(ValueError, match=r"image: shape \[4, 64, 64\], the blob's CNN reads \[4, 480, 480\]"):
        ctl.reset([5.0], (0, 0, 0, 1), image=np.zeros((4, 64, 64), np.uint8))
    with pytest.raises(TypeError, match="image: dtype float64, expected uint8 or float32"):
        ctl.reset([5.0], (0, 0, 0, 1), image=np.zeros((4, 480, 480)))
    # An explicit image equal to the task's rendering gives the same controls as rendering.
    rendered = tfstl.Controller(blob, "tf")
    rendered.reset([5.0], (0, 0, 0, 1))
    blank = np.zeros((4, 480, 480), np.uint8)
    ctl.reset([5.0], (0, 0, 0, 1), image=blank)
    u_blank, _ = ctl.step([0, 0, 0, 1])
    u_rend, _ = rendered.step([0, 0, 0, 1])
    assert u_blank != u_rend  # the image matters
    ctl.reset([5.0], (0, 0, 0, 1), image=blank.astype(np.float32))
    assert ctl.step([0, 0, 0, 1])[0] == u_blank


def test_simulate_matches_cli_json(cli, repo):
    args = ["simulate", "--weights", H32, "--trials", "3", "--strategies", "tf,tfstar1",
            "--seed", "5", "--json"]
    want = cli.json(args)
    got = tfstl.simulate(repo / H32, trials=3, strategies=["tf", "tfstar1"], seed=5)

    def strip(v):
        """Drops the timings, which differ between runs."""
        if isinstance(v, dict):
            return {k: strip(x) for k, x in v.items() if k not in ("seconds", "timing", "step_ns", "step_cpu_ns")}
        if isinstance(v, list):
            return [strip(x) for x in v]
        return v

    assert got["weights"] == str(repo / H32) and want["weights"] == H32
    got["weights"] = want["weights"]
    # Each worst trial's replay command names the blob as it was given.
    for v in got["verification"]:
        for w in v["worst"]:
            assert f"--weights {repo / H32} " in w["replay"]
            w["replay"] = w["replay"].replace(str(repo / H32), H32)
    assert strip(got) == strip(want)
    assert got["trials"] == 3 and len(got["results"]) == 3


class PaperPolicy(torch.nn.Module):
    """The paper's STLCNNPolicy layout with an MLP environment encoder (`env_mlp`)."""

    def __init__(self, np_=1, ne=16, nh=32):
        super().__init__()
        self.env_mlp = torch.nn.Sequential(
            torch.nn.Linear(np_, ne), torch.nn.Tanh(), torch.nn.Linear(ne, ne), torch.nn.Tanh()
        )
        self.lstm = torch.nn.LSTM(4, nh)
        self.proj = torch.nn.Sequential(torch.nn.Linear(nh, 2))

        def init():
            return torch.nn.Sequential(
                torch.nn.Linear(ne + 4, nh), torch.nn.Tanh(), torch.nn.Linear(nh, nh),
                torch.nn.Tanh(), torch.nn.Linear(nh, nh),
            )

        self.initialize_rnn_h = init()
        self.initialize_rnn_c = init()


def test_convert_gives_the_cli_bytes(cli, repo, tmp_path):
    torch.manual_seed(0)
    sd = dict(PaperPolicy().state_dict())
    sd["stats.mean"] = torch.tensor([5.0, 7.0, 1.5, 0.6, -0.4, 0.0])
    sd["stats.std"] = torch.tensor([1.5, 5.0, 0.4, 0.7, 0.6, 0.2])
    path = tmp_path / "policy.safetensors"
    tfstl._tfstl._write_safetensors(tfstl._tensor_items(sd), str(path))
    out = tmp_path / "cli.tfw"
    for _ in range(2):  # a second try if the date changed between the two conversions
        cli.run(["convert", "--from", "pytorch", str(path), "--task", "coverage", "-o", str(out)])
        got = tfstl.convert(sd, task="coverage", source=str(path))
        if got == out.read_bytes():
            break
    assert got == out.read_bytes()
    blob = tfstl.Blob.from_bytes(got)
    assert blob.info()["provenance"]["source"] == str(path)
    # A numpy state_dict and explicit stats give the same blob.
    np_sd = {k: v.numpy() for k, v in sd.items() if not k.startswith("stats.")}
    stats = {"mean": sd["stats.mean"].tolist(), "std": sd["stats.std"].tolist()}
    assert tfstl.convert(np_sd, task="coverage", stats=stats, source=str(path)) == got
    # The converted controller runs.
    ctl = tfstl.Controller(blob, "tf")
    ctl.reset([5.0], (0, 0, 0, 1))
    ctl.step((0, 0, 0, 1))


def test_convert_errors(cli, tmp_path):
    torch.manual_seed(0)
    sd = dict(PaperPolicy().state_dict())
    with pytest.raises(ValueError, match="no standardisation statistics"):
        tfstl.convert(sd, task="coverage")
    sd64 = {k: v.double() for k, v in sd.items()}
    sd64["stats.mean"] = torch.zeros(6)
    sd64["stats.std"] = torch.ones(6)
    with pytest.raises(ValueError, match="is f64, expected float32"):
        tfstl.convert(sd64, task="coverage")
    broken = dict(sd)
    broken["lstm.weight_hh_l0"] = torch.zeros(3, 3)
    broken["stats.mean"] = torch.zeros(6)
    broken["stats.std"] = torch.ones(6)
    with pytest.raises(ValueError, match=r"state_dict: .*lstm"):
        tfstl.convert(broken, task="coverage")
    with pytest.raises(TypeError, match="expected a torch tensor or numpy array"):
        tfstl.convert({"a": [1.0]}, task="coverage")

"""ONNX export and the onnxruntime engine: the graphs, skipping the encoder graph, and poses
within 1e-4 of PyTorch's (tiny preset; the export takes seconds, so it is done once)."""

from __future__ import annotations

import json
import sys

import numpy as np
import pytest
import torch

from vsvio.cli import main
from vsvio.inference import StreamingVIO
from vsvio.model import build_model, save_checkpoint

pytest.importorskip("onnxruntime")
pytest.importorskip("onnxscript")

POSE_ATOL = 1e-4  # the bound for onnxruntime against PyTorch (fp32 both)
FRAMES = 20


def _model():
    torch.manual_seed(0)
    model = build_model("tiny")
    with torch.no_grad():  # non-default BN statistics, an undecided policy, visible vision
        for module in model.modules():
            if isinstance(module, torch.nn.modules.batchnorm._BatchNorm):
                module.running_mean.uniform_(-0.1, 0.1)
                module.running_var.uniform_(0.5, 1.5)
        model.policy.net[-1].weight.mul_(0.3)
        model.visual_encoder.visual_head.weight.mul_(20.0)
    return model.eval()


def _stream(model, n=FRAMES, seed=1):
    h, w = model.config.image_size
    rng = np.random.default_rng(seed)
    texture = rng.integers(0, 256, (3, h, w + 4 * n), dtype=np.uint8)
    frames = np.stack([texture[:, :, 4 * k : 4 * k + w] for k in range(n)])
    imu = rng.normal(0, 0.5, (10 * (n - 1) + 1, 6)).astype(np.float32)
    imu[:, 2] += 9.81
    return torch.from_numpy(np.ascontiguousarray(frames)), imu


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    """A tiny checkpoint and the folder ``vsvio export`` writes from it."""
    root = tmp_path_factory.mktemp("onnx")
    model = _model()
    checkpoint = root / "tiny.pt"
    save_checkpoint(checkpoint, model)
    code = main(["export", "--checkpoint", str(checkpoint), "--out", str(root / "graphs")])
    assert code == 0
    return model, checkpoint, root / "graphs"


class _CountingSession:
    def __init__(self, session):
        self.session, self.calls = session, 0

    def run(self, *args, **kwargs):
        self.calls += 1
        return self.session.run(*args, **kwargs)


@pytest.mark.slow
def test_export_writes_the_graphs_and_the_manifest(exported):
    import onnx

    model, _, folder = exported
    info = json.loads((folder / "vsvio_onnx.json").read_text())
    assert info["model_config"] == model.config.to_dict()
    h, w = model.config.image_size
    for key, name in (("encoder", "visual_encoder.onnx"), ("step", "step.onnx"),
                      ("policy", "policy.onnx")):  # fmt: skip
        graph = onnx.load(folder / name)
        onnx.checker.check_model(graph)
        assert [i.name for i in graph.graph.input] == info["graphs"][key]["inputs"]
    encoder = onnx.load(folder / "visual_encoder.onnx").graph
    dims = [d.dim_value for d in encoder.input[0].type.tensor_type.shape.dim]
    assert (
        dims == [1, 3, h, w]
        and encoder.input[0].type.tensor_type.elem_type == onnx.TensorProto.UINT8
    )
    # The step graph holds the 1-D inertial convolutions only: the 2-D encoder is apart.
    step = onnx.load(folder / "step.onnx").graph
    ranks = {t.name: len(t.dims) for t in step.initializer}
    conv_ranks = [ranks.get(n.input[1]) for n in step.node if n.op_type == "Conv"]
    assert conv_ranks == [3, 3, 3]


@pytest.mark.slow
@pytest.mark.parametrize("selection", ["full", "regular:3", "learned"])
def test_onnxruntime_matches_pytorch_and_skips_the_encoder_graph(exported, selection):
    from vsvio.engine.onnx import OnnxEngine
    from vsvio.export import read_export
    from vsvio.model.config import ModelConfig

    model, _, folder = exported
    frames, imu = _stream(model)
    info, graphs = read_export(folder)  # what `vsvio export` wrote
    engine = OnnxEngine(graphs, ModelConfig.from_dict(info["model_config"]), threads=1)
    counter = engine.sessions["encoder"] = _CountingSession(engine.sessions["encoder"])
    ref = StreamingVIO(model, selection, seed=3).run(frames, imu)
    got = StreamingVIO(model, selection, seed=3, engine=engine).run(frames, imu)
    assert np.array_equal(got["decisions"], ref["decisions"])
    assert counter.calls == int(ref["decisions"].sum())  # the encoder graph ran only there
    assert np.abs(got["rel_poses"] - ref["rel_poses"]).max() <= POSE_ATOL
    assert np.abs(got["poses"] - ref["poses"]).max() <= POSE_ATOL
    if selection == "learned":
        assert 0 < ref["decisions"][1:].mean() < 1
        assert np.allclose(got["probs"], ref["probs"], atol=1e-5, equal_nan=True)


def _write_drive(model, root, n=12):
    """A KITTI-layout sequence ``00`` of the model's size under ``root/data``: ``root/data``."""
    from vsvio.sim.writer import write_sequence

    frames, imu = _stream(model, n=n, seed=2)
    poses = np.repeat(np.eye(4)[None], n, axis=0)
    poses[:, 2, 3] = np.arange(n) * 1.0
    images = [f.permute(1, 2, 0).numpy() for f in frames]
    calib = {f"P{i}": np.hstack([np.eye(3), np.zeros((3, 1))]) for i in range(4)}
    write_sequence(root / "data", "00", images, poses, imu.astype(np.float64),
                   np.arange(n) * 0.1, calib)  # fmt: skip
    return root / "data"


@pytest.mark.slow
def test_cli_run_with_the_onnx_engine_matches_the_reference(exported, tmp_path, capsys):
    model, checkpoint, _ = exported
    _write_drive(model, tmp_path)
    out = {}
    for engine in ("reference", "onnx"):
        argv = ["run", "--checkpoint", str(checkpoint), "--data", str(tmp_path / "data"),
                "--sequence", "00", "--selection", "regular:2", "--engine", engine,
                "--out", str(tmp_path / engine)]  # fmt: skip
        assert main(argv) == 0
        out[engine] = np.loadtxt(tmp_path / engine / "00_pred.txt")
    assert out["reference"].shape == (12, 12)
    assert np.abs(out["onnx"] - out["reference"]).max() <= POSE_ATOL


@pytest.mark.slow
def test_an_export_folder_goes_wherever_a_checkpoint_does(exported, tmp_path, monkeypatch):
    """``run`` and ``evaluate`` from the folder ``vsvio export`` wrote give the poses of the
    checkpoint it came from, without exporting anything again; other engines refuse it."""
    from vsvio.errors import CheckpointError, ModelError

    monkeypatch.setenv("VSVIO_CACHE", str(tmp_path / "cache"))
    model, checkpoint, folder = exported
    info = json.loads((folder / "vsvio_onnx.json").read_text())
    assert info["source"] == str(checkpoint) and "vsvio_version" in info["meta"]
    data = _write_drive(model, tmp_path)
    out = {}
    for name, source, engine in (("torch", checkpoint, "reference"), ("folder", folder, "onnx")):
        argv = ["run", "--checkpoint", str(source), "--data", str(data), "--sequence", "00",
                "--selection", "regular:2", "--engine", engine, "--no-plots",
                "--out", str(tmp_path / name)]  # fmt: skip
        assert main(argv) == 0
        out[name] = np.loadtxt(tmp_path / name / "00_pred.txt")
    assert np.abs(out["folder"] - out["torch"]).max() <= POSE_ATOL
    assert json.loads((tmp_path / "folder" / "run.json").read_text())["engine"] == "onnx"
    assert not (tmp_path / "cache").exists()  # the folder's graphs ran: no export was made

    argv = ["evaluate", "--data", str(data), "--sequences", "00", "--seeds", "1",
            "--engine", "onnx", "--method", f"folder={folder}:regular:2",
            "--method", f"checkpoint={checkpoint}:regular:2", "--no-plots", "--no-matched",
            "--out", str(tmp_path / "eval")]  # fmt: skip
    assert main(argv) == 0
    methods = json.loads((tmp_path / "eval" / "results.json").read_text())["methods"]
    both = [methods[m]["mean"]["t_rmse"] for m in ("folder", "checkpoint")]
    assert both[0] == pytest.approx(both[1], abs=1e-5)

    frames, imu = _stream(model)
    ref = StreamingVIO(model, "regular:3").run(frames, imu)
    got = StreamingVIO.from_checkpoint(folder, "regular:3", engine="onnx").run(frames, imu)
    assert np.abs(got["poses"] - ref["poses"]).max() <= POSE_ATOL
    with pytest.raises(CheckpointError, match="only the onnx engine runs it"):
        StreamingVIO.from_checkpoint(folder)
    with pytest.raises(ModelError, match="runs the folder's own int8 encoder"):
        StreamingVIO.from_checkpoint(folder, engine="onnx", dtype="int8")  # fp32 graphs only


@pytest.mark.slow
def test_an_export_folder_keeps_the_sensor_setup_run_checks(exported, tmp_path, capsys):
    import shutil

    model, _, folder = exported
    data = _write_drive(model, tmp_path)
    shutil.copytree(folder, tmp_path / "graphs")
    manifest = tmp_path / "graphs" / "vsvio_onnx.json"
    info = json.loads(manifest.read_text())
    info["meta"]["sensor"] = {"frame_rate": 10.0, "gravity": "+x"}  # trained on EuRoC axes
    manifest.write_text(json.dumps(info))
    argv = ["run", "--checkpoint", str(tmp_path / "graphs"), "--data", str(data),
            "--sequence", "00", "--engine", "onnx", "--out", str(tmp_path / "run")]  # fmt: skip
    assert main(argv) == 2
    assert "gravity" in capsys.readouterr().err and not (tmp_path / "run").exists()


def test_export_without_the_packages_says_what_to_install(tmp_path, monkeypatch, capsys):
    checkpoint = tmp_path / "tiny.pt"
    save_checkpoint(checkpoint, build_model("tiny"))
    monkeypatch.setitem(sys.modules, "onnxscript", None)  # makes `import onnxscript` fail
    code = main(["export", "--checkpoint", str(checkpoint), "--out", str(tmp_path / "g")])
    err = capsys.readouterr().err
    assert code == 2 and "onnxscript" in err and "pip install" in err
    assert not (tmp_path / "g").exists()


def test_export_refuses_an_existing_folder(tmp_path, capsys):
    checkpoint = tmp_path / "tiny.pt"
    save_checkpoint(checkpoint, build_model("tiny"))
    (tmp_path / "g").mkdir()
    assert main(["export", "--checkpoint", str(checkpoint), "--out", str(tmp_path / "g")]) == 2
    assert "exists" in capsys.readouterr().err


def test_onnx_engine_refuses_bf16_and_bad_folders(tmp_path):
    from vsvio.engine import build_engine
    from vsvio.errors import VSVIOError
    from vsvio.export import ExportError, read_export

    with pytest.raises(VSVIOError, match="the onnx engine runs fp32 or int8"):
        build_engine(build_model("tiny"), "onnx", dtype="bf16")
    with pytest.raises(ExportError, match="vsvio_onnx.json"):
        read_export(tmp_path)


@pytest.mark.slow
def test_a_model_without_inertial_on_seen_gaps_exports_as_it_streams(tmp_path):
    from vsvio.engine.onnx import OnnxEngine
    from vsvio.export import export_onnx, read_export
    from vsvio.model.config import ModelConfig

    paper = _model()
    with torch.no_grad():  # an inertial feature that moves the poses
        paper.inertial_encoder.proj.weight.mul_(20.0)
    model = build_model("tiny", inertial_with_vision=False)
    model.load_state_dict(paper.state_dict())  # no parameter depends on the switch
    model.eval()
    export_onnx(model, tmp_path / "graphs")
    info, graphs = read_export(tmp_path / "graphs")
    engine = OnnxEngine(graphs, ModelConfig.from_dict(info["model_config"]), threads=1)
    frames, imu = _stream(model)
    ref = StreamingVIO(model, "regular:3").run(frames, imu)
    got = StreamingVIO(model, "regular:3", engine=engine).run(frames, imu)
    assert (
        np.abs(
            ref["rel_poses"] - StreamingVIO(paper, "regular:3").run(frames, imu)["rel_poses"]
        ).max()
        > 1e-3
    )
    assert np.abs(got["rel_poses"] - ref["rel_poses"]).max() <= POSE_ATOL


@pytest.mark.slow
def test_a_standardized_policy_exports_with_its_statistics(tmp_path):
    from vsvio.engine.onnx import OnnxEngine
    from vsvio.export import export_onnx, read_export
    from vsvio.model.config import ModelConfig

    torch.manual_seed(0)
    model = build_model("tiny", policy_standardize=True)
    with torch.no_grad():  # statistics far from the identity, an undecided policy
        model.policy.input_norm.running_mean.uniform_(-1, 1)
        model.policy.input_norm.running_var.uniform_(0.01, 4)
        model.policy.net[-1].weight.mul_(0.3)
    model.eval()
    export_onnx(model, tmp_path / "graphs")
    info, graphs = read_export(tmp_path / "graphs")
    engine = OnnxEngine(graphs, ModelConfig.from_dict(info["model_config"]), threads=1)
    frames, imu = _stream(model)
    ref = StreamingVIO(model, "learned", seed=3).run(frames, imu)
    got = StreamingVIO(model, "learned", seed=3, engine=engine).run(frames, imu)
    assert np.array_equal(got["decisions"], ref["decisions"])
    assert np.allclose(got["probs"], ref["probs"], atol=1e-5, equal_nan=True)


@pytest.mark.slow
def test_export_prints_no_torchvision_warnings(tmp_path):
    # without torchvision the exporter logged four "Skipping torchvision::…" lines a graph
    import subprocess

    checkpoint = tmp_path / "tiny.pt"
    save_checkpoint(checkpoint, _model())
    done = subprocess.run(
        [sys.executable, "-m", "vsvio", "export", "--checkpoint", str(checkpoint),
         "--out", str(tmp_path / "g")],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert "torchvision" not in done.stdout + done.stderr
    assert (done.stdout + done.stderr).count("wrote") == 4


@pytest.mark.slow
def test_an_export_is_cached_by_the_models_content(monkeypatch, tmp_path):
    import vsvio.export as export

    monkeypatch.setenv("VSVIO_CACHE", str(tmp_path))
    model = _model()
    first = export.cached_graphs(model)
    assert len(list((tmp_path / "onnx").iterdir())) == 1

    def no_export(_model):
        raise AssertionError("exported again")

    monkeypatch.setattr(export, "export_graphs", no_export)
    assert export.cached_graphs(model) == first  # from the cache, byte for byte
    changed = _model()
    with torch.no_grad():
        changed.pose_net.regressor[-1].bias.add_(1.0)
    assert export.model_digest(changed) != export.model_digest(model)
    with pytest.raises(AssertionError, match="exported again"):
        export.cached_graphs(changed)  # other weights: not served from the cache

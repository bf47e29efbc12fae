"""`mjxfoot doctor` on this machine, and that a version mismatch is reported with its fix."""

from mjxfoot import doctor


def test_doctor_passes_here(model_dir):
    out = doctor.run(model_dir)
    assert out["all_ok"], out
    assert [r["check"] for r in out["checks"]] == ["backend", "versions", "mujoco", "cache",
                                                   "model", "memory"]


def test_doctor_reports_mismatched_mujoco(monkeypatch):
    monkeypatch.setattr(doctor, "_version", lambda d: {"mujoco": "3.17.0"}.get(d, "4.0.0"))
    ok, line = doctor.check_mujoco()
    assert not ok and "pip install mujoco==3.17.0 mujoco-mjx==3.17.0" in line


def test_doctor_flags_cpu_fallback_with_a_gpu(monkeypatch):
    monkeypatch.setattr(doctor, "_gpu_present", lambda: True)
    ok, line = doctor.check_backend()
    import jax

    assert ok == (jax.default_backend() != "cpu")
    if not ok:
        assert "fell back to the CPU" in line

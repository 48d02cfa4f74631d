"""A first compilation into an empty cache folder (issue 21, drawn mutant on ``codegen._build``'s arguments).

Most tests find their libraries already built, so the build path itself ran for few of them.  Here a
new Function is compiled into a fresh ``cache_dir``: it must evaluate like the CasADi VM, its library
must sit in ``<cache_dir>/<key>/<key>.so`` (key = ``<name>-<content hash>``), the announcement on
stderr must give the content hash of that key, and nothing may be written in the working folder.
"""
import casadi as ca

from hsv_casadi.core.codegen import CodegenOptions, _compiled


def test_first_build_lands_in_its_key_folder_and_evaluates_like_the_vm(tmp_path, monkeypatch, capsys):
    cwd = tmp_path / "cwd"
    cwd.mkdir()
    monkeypatch.chdir(cwd)
    x = ca.SX.sym("x", 2)
    fn = ca.Function("hsv_fresh_cache_probe", [x], [ca.vertcat(x[0] * x[1] + 3.0, ca.sin(x[0]) - x[1])])
    cache = tmp_path / "cache"
    native, key = _compiled(fn, CodegenOptions(cache_dir=str(cache), verbose=True))
    assert key.startswith("hsv_fresh_cache_probe-")
    digest = key.split("-", 1)[1]
    assert (cache / key / f"{key}.so").is_file()
    assert list(cwd.iterdir()) == []
    err = capsys.readouterr().err
    assert f"hash {digest}" in err, err
    for v in ([0.3, -1.2], [2.0, 5.0]):
        assert float(ca.norm_inf(native(v) - fn(v))) == 0.0

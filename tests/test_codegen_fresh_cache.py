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


def test_the_provenance_record_names_what_the_library_was_compiled_from(tmp_path):
    """``<key>.so.key`` holds the format, the library's SHA-256 and size, then the key as JSON in its documented
    order (name, C source, compiler, flags, machine, system, CasADi): checked against hashlib, the generated
    source and the platform, not against the code that writes it."""
    import hashlib
    import json
    import platform

    from hsv_casadi.core.codegen import generate_source

    x = ca.SX.sym("x", 2)
    fn = ca.Function("hsv_record_probe", [x], [ca.vertcat(x[0] - 2.0 * x[1], ca.cos(x[1]))])
    options = CodegenOptions(cache_dir=str(tmp_path / "cache"))
    _, key = _compiled(fn, options)
    lib = tmp_path / "cache" / key / f"{key}.so"
    record = lib.with_name(lib.name + ".key").read_text()
    assert record.endswith("\n") and record.count("\n") == 1
    magic, version, sha, size, key_json = record.rstrip("\n").split(" ", 4)
    data = lib.read_bytes()
    assert (magic, version) == ("hsv-library", "1")
    assert sha == hashlib.sha256(data).hexdigest() and int(size) == len(data)
    fields = json.loads(key_json)
    assert fields[0] == "hsv_record_probe"
    assert fields[1] == generate_source(fn) and "hsv_record_probe" in fields[1]
    assert fields[2] == options.compiler and fields[4] == " ".join(options.flags)
    assert fields[5:] == [platform.machine(), platform.system(), ca.__version__]


def test_a_truncated_cached_library_is_rebuilt_in_place_and_evaluates_like_the_vm(tmp_path, monkeypatch, capsys):
    """A cached library whose bytes no longer match its checksum (a torn copy) is compiled again at the same
    path, said so on stderr, with its provenance record and source beside it."""
    import json

    from hsv_casadi.core import codegen

    monkeypatch.chdir(tmp_path)
    x = ca.SX.sym("x", 2)
    fn = ca.Function("hsv_torn_cache_probe", [x], [ca.vertcat(x[0] * x[0] - x[1], ca.exp(x[1]))])
    cache = tmp_path / "cache"
    # built but not loaded here (a loaded library must not be cut under its mapping), as an earlier process left it
    _, key = codegen._compiled_source(fn.name(), codegen.generate_source(fn), lambda lib: None,
                                      CodegenOptions(cache_dir=str(cache)))
    monkeypatch.delitem(codegen._LOADED, key)
    lib = cache / key / f"{key}.so"
    whole = lib.read_bytes()
    lib.write_bytes(whole[: len(whole) // 2])
    capsys.readouterr()
    native, again = _compiled(fn, CodegenOptions(cache_dir=str(cache)))
    err = capsys.readouterr().err
    assert again == key and f"hsv: cached library {lib}" in err and "rebuilding it" in err, err
    assert lib.read_bytes() == whole  # the same compiler and source give the same bytes
    fields = json.loads(lib.with_name(lib.name + ".key").read_text().rstrip("\n").split(" ", 4)[4])
    assert fields[0] == "hsv_torn_cache_probe" and (cache / key / "hsv_torn_cache_probe.c").read_text() == fields[1]
    for v in ([0.3, -1.2], [2.0, 0.5]):
        assert float(ca.norm_inf(native(v) - fn(v))) == 0.0


def test_an_intact_cached_library_that_fails_to_load_is_rebuilt_once_and_loaded(tmp_path, monkeypatch, capsys):
    """Bytes and record of the key intact, but the load fails (a changed system library): said on stderr,
    compiled again at the same path under its own name, and that library is loaded."""
    from hsv_casadi.core import codegen

    monkeypatch.chdir(tmp_path)
    x = ca.SX.sym("x", 2)
    fn = ca.Function("hsv_reload_probe", [x], [ca.vertcat(x[1] - x[0], x[0] * ca.cos(x[1]))])
    options = CodegenOptions(cache_dir=str(tmp_path / "cache"))
    name, source = fn.name(), codegen.generate_source(fn)
    _, key = codegen._compiled_source(name, source, lambda lib: None, options)  # an earlier process built it
    monkeypatch.delitem(codegen._LOADED, key)
    lib = tmp_path / "cache" / key / f"{key}.so"
    loads = []

    def load(path):
        loads.append(path)
        if len(loads) == 1:
            raise OSError(f"{path}: undefined symbol: from_a_changed_libm")
        return ca.external(name, str(path))

    capsys.readouterr()
    native, again = codegen._compiled_source(name, source, load, options)
    err = capsys.readouterr().err
    assert again == key and loads == [lib, lib]
    assert err == f"hsv: cached library {lib} failed to load ({lib}: undefined symbol: from_a_changed_libm); rebuilding it\n"
    assert (lib.parent / f"{name}.c").read_text() == source and codegen._library_problem(lib) is None
    for v in ([0.3, -1.2], [2.0, 0.5]):
        assert float(ca.norm_inf(native(v) - fn(v))) == 0.0


def test_a_cached_library_that_is_a_link_is_not_followed_but_rebuilt_as_a_file(tmp_path, monkeypatch, capsys):
    """A link in place of the library (even to the right bytes) is not read through: it is named as not a
    regular file and replaced by a compiled file."""
    import os

    from hsv_casadi.core import codegen

    monkeypatch.chdir(tmp_path)
    x = ca.SX.sym("x", 2)
    fn = ca.Function("hsv_link_probe", [x], [ca.vertcat(x[0] + 2.0 * x[1], ca.sin(x[1]) * x[0])])
    options = CodegenOptions(cache_dir=str(tmp_path / "cache"))
    name, source = fn.name(), codegen.generate_source(fn)
    _, key = codegen._compiled_source(name, source, lambda lib: None, options)
    monkeypatch.delitem(codegen._LOADED, key)
    lib = tmp_path / "cache" / key / f"{key}.so"
    elsewhere = tmp_path / "elsewhere.so"
    os.replace(lib, elsewhere)
    lib.symlink_to(elsewhere)
    capsys.readouterr()
    native, _ = _compiled(fn, options)
    err = capsys.readouterr().err
    assert err == f"hsv: cached library {lib} cannot be read (not a regular file); rebuilding it\n"
    assert not lib.is_symlink() and lib.read_bytes() == elsewhere.read_bytes()
    for v in ([0.3, -1.2], [2.0, 0.5]):
        assert float(ca.norm_inf(native(v) - fn(v))) == 0.0

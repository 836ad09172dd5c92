"""The persistent program cache: exported once, read back by a "new process", equal results, safe keys."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import atmos_jax
from atmos_jax import forget_loaded_programs, persistent_call


def _affine(x, params, scale):
    return x * params.c * scale, jnp.sum(x) + params.v


@pytest.fixture
def cache_dir(tmp_path):
    old = jax.config.jax_compilation_cache_dir
    jax.config.update("jax_compilation_cache_dir", str(tmp_path))
    forget_loaded_programs()
    yield tmp_path / "atmos-jax-export"
    jax.config.update("jax_compilation_cache_dir", old)
    forget_loaded_programs()


def test_without_a_cache_dir_it_is_a_plain_jit(tmp_path):
    assert jax.config.jax_compilation_cache_dir in (None, "")
    assert atmos_jax.export_cache_dir() is None
    a, b = persistent_call(_affine, jnp.arange(3.0), atmos_jax.Params(c=2.0), 3.0)
    np.testing.assert_allclose(a, [0.0, 6.0, 12.0])
    np.testing.assert_allclose(b, 3.0 + 4.0)


def test_a_second_process_reads_the_program_instead_of_tracing(cache_dir, monkeypatch):
    x, p = jnp.linspace(0.0, 1.0, 5), atmos_jax.Params(c=0.5, v=3.5)
    first = persistent_call(_affine, x, p, 2.0)
    files = list(cache_dir.glob("*.bin"))
    assert len(files) == 1
    forget_loaded_programs()  # as a new process would start

    def no_export(*a, **k):
        raise AssertionError("the program was traced and exported again")

    monkeypatch.setattr(jax.export, "export", no_export)
    second = persistent_call(_affine, x, atmos_jax.Params(c=0.25, v=1.0), 2.0)  # new values, same program
    np.testing.assert_allclose(second[0], np.asarray(x) * 0.25 * 2.0)
    np.testing.assert_allclose(second[1], float(np.sum(x)) + 1.0)
    np.testing.assert_allclose(first[0], np.asarray(x) * 0.5 * 2.0)


def test_static_arguments_and_shapes_are_in_the_key(cache_dir):
    x = jnp.ones(4)
    persistent_call(_affine, x, atmos_jax.Params(), 2.0)
    out = persistent_call(_affine, x, atmos_jax.Params(), 3.0)  # another static scale: another program
    np.testing.assert_allclose(out[0], np.ones(4) * float(atmos_jax.Params().c) * 3.0)
    persistent_call(_affine, jnp.ones(6), atmos_jax.Params(), 3.0)  # another shape
    assert len(list(cache_dir.glob("*.bin"))) == 3


def test_a_damaged_file_is_exported_again(cache_dir):
    x = jnp.arange(2.0)
    persistent_call(_affine, x, atmos_jax.Params(), 1.0)
    (path,) = cache_dir.glob("*.bin")
    path.write_bytes(b"not a program")
    forget_loaded_programs()
    out = persistent_call(_affine, x, atmos_jax.Params(c=1.0), 1.0)
    np.testing.assert_allclose(out[0], [0.0, 1.0])
    assert path.stat().st_size > 100


def test_compiler_options_without_a_cache_dir_keep_the_values():
    assert atmos_jax.export_cache_dir() is None
    x = jnp.linspace(0.0, 2.0, 7)
    plain = persistent_call(_affine, x, atmos_jax.Params(c=1.5), 2.0)
    quick = persistent_call(_affine, x, atmos_jax.Params(c=1.5), 2.0,
                            compiler_options={"xla_backend_optimization_level": 0})
    np.testing.assert_allclose(quick[0], plain[0], rtol=1e-12)
    np.testing.assert_allclose(quick[1], plain[1], rtol=1e-12)
    single = persistent_call(jnp.sum, x, compiler_options={"xla_backend_optimization_level": 0})
    assert np.ndim(single) == 0 and float(single) == pytest.approx(float(np.sum(x)))


def test_differentiable_and_committed_inputs_with_a_cache_dir(cache_dir):
    x, p = jnp.linspace(0.0, 1.0, 5), atmos_jax.Params(c=0.5, v=3.5)
    # under a transformation it is the plain jit (the kept programs are compiled for concrete inputs)
    grad = jax.grad(lambda c: persistent_call(_affine, x, atmos_jax.Params(c=c, v=3.5), 2.0)[1] +
                    jnp.sum(persistent_call(_affine, x, atmos_jax.Params(c=c, v=3.5), 2.0)[0]))(0.5)
    np.testing.assert_allclose(grad, 2.0 * float(np.sum(x)), rtol=1e-6)
    # a program's own (committed) outputs fed back in: the same compiled program, no error
    a, _ = persistent_call(_affine, x, p, 2.0)
    b, _ = persistent_call(_affine, a, p, 2.0)
    np.testing.assert_allclose(b, np.asarray(x) * 0.5 * 2.0 * 0.5 * 2.0)

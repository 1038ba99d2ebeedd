"""The compiled kernels (everything else is in pyproject.toml).

ratess.steps._ctriangles is the triangle certificate's loop in C (Cython).  It is
optional: without a C compiler the install goes on and ratess runs the same
certificate in numpy (ratess.steps.triangles.COMPILED tells which)."""
from Cython.Build import cythonize
from setuptools import Extension, setup

setup(
    ext_modules=cythonize(
        [
            Extension(
                "ratess.steps._ctriangles",
                ["ratess/steps/_ctriangles.pyx"],
                # no fused multiply-add: the loop keeps numpy's roundings, operation by operation
                extra_compile_args=["-O2", "-ffp-contract=off"],
                optional=True,
            )
        ],
        compiler_directives={"language_level": "3"},
    )
)

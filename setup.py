"""The compiled kernels (everything else is in pyproject.toml).

ratess.steps._ctriangles is the triangle certificate's loop in C (Cython),
ratess.steps._csurfaces the patches' second-derivative bounds', ratess._cbezier the
patches' restriction to boxes, ratess._cedges the curve evaluation's and the pcurve chord
bulges'.  All are optional: without a C compiler the
install goes on and ratess runs the same computations in numpy (COMPILED in
ratess.steps.triangles, ratess.steps.surfaces, ratess.bezier and ratess.edges tells which)."""
from Cython.Build import cythonize
from setuptools import Extension, setup

setup(
    ext_modules=cythonize(
        [
            Extension(
                "ratess._cbezier",
                ["ratess/_cbezier.pyx"],
                extra_compile_args=["-O2", "-ffp-contract=off"],
                optional=True,
            ),
            Extension(
                "ratess._cedges",
                ["ratess/_cedges.pyx"],
                extra_compile_args=["-O2", "-ffp-contract=off"],
                optional=True,
            ),
            Extension(
                "ratess.steps._csurfaces",
                ["ratess/steps/_csurfaces.pyx"],
                extra_compile_args=["-O2", "-ffp-contract=off"],
                optional=True,
            ),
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

"""The compiled kernels (everything else is in pyproject.toml).

ratess.steps._ctriangles is the triangle certificate's loop in C (Cython),
ratess.steps._csurfaces the patches' second-derivative bounds' (and, since session 15,
the gradient bounds' and the ruled patches' bounds'), ratess._cbezier the
patches' restriction to boxes, ratess._cedges the curve evaluation's and the pcurve chord
bulges', ratess._cstepfile the STEP text's screens.  All are optional: without a C compiler the
install goes on and ratess runs the same computations in numpy (COMPILED in
ratess.steps.triangles, ratess.steps.surfaces, ratess.steps.gradients, ratess.steps.extrusion,
ratess.bezier and ratess.edges tells which)."""
from Cython.Build import cythonize
from setuptools import Extension, setup

# module -> source; no fused multiply-add: the loops keep numpy's roundings, operation by operation
KERNELS = {
    "ratess._cbezier": "ratess/_cbezier.pyx",
    "ratess._cdomain": "ratess/_cdomain.pyx",
    "ratess._cedges": "ratess/_cedges.pyx",
    "ratess._cstepfile": "ratess/_cstepfile.pyx",
    "ratess.steps._csurfaces": "ratess/steps/_csurfaces.pyx",
    "ratess.steps._ctriangles": "ratess/steps/_ctriangles.pyx",
}

setup(
    ext_modules=cythonize(
        [Extension(name, [src], extra_compile_args=["-O2", "-ffp-contract=off"], optional=True)
         for name, src in KERNELS.items()],
        compiler_directives={"language_level": "3"},
    )
)

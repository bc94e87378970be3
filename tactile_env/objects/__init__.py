"""The objects that rest on the table: six built-in shapes, mesh files, procedural shapes.

Every object is an :class:`ObjectMesh` in the workspace frame of :mod:`tactile_env.workspace`
(table top z = 0, metres), built by :func:`make_object` from a spec. numpy/trimesh only; the
simulator loads the triangles as static concave triangle meshes. One module per concern:

==================  ==========================================================================
``mesh``            :class:`ObjectMesh`, the frozen triangle mesh, and the ``Mesh`` pair
``specs``           the grammar of object specs and lists; :func:`make_object`
``primitives``      closed meshes from profiles (extrusions) and a cosine dome
``placement``       centring on the table, the workspace check and its messages
``builtins``        the six built-in objects of the paper (their sizes are in its docstring)
``procedural``      the procedural "train" and "test" families
``files``           reading .obj, .stl and .urdf files into one mesh
``simplification``  vertex clustering of mesh files with more than :data:`MAX_MESH_FACES` faces
``fitting``         a mesh file's stable pose, scale and place in the workspace
==================  ==========================================================================
"""

from tactile_env.objects.builtins import OBJECT_NAMES
from tactile_env.objects.files import MESH_SUFFIXES
from tactile_env.objects.fitting import FIT_FILL_FRACTION, FIT_MAX_HEIGHT_M
from tactile_env.objects.mesh import Mesh, ObjectMesh
from tactile_env.objects.placement import FIT_HEIGHT_FRACTION
from tactile_env.objects.procedural import FAMILY_ID, PROCEDURAL_MARGIN_M
from tactile_env.objects.simplification import MAX_MESH_FACES
from tactile_env.objects.specs import FAMILY_SPECS, expand_object_specs, make_object

__all__ = [
    "FAMILY_ID",
    "FAMILY_SPECS",
    "FIT_FILL_FRACTION",
    "FIT_HEIGHT_FRACTION",
    "FIT_MAX_HEIGHT_M",
    "MAX_MESH_FACES",
    "MESH_SUFFIXES",
    "OBJECT_NAMES",
    "PROCEDURAL_MARGIN_M",
    "Mesh",
    "ObjectMesh",
    "expand_object_specs",
    "make_object",
]

"""
JSON documents in and out: validation, the document API and the ``formclosure`` command line.

``schemas`` (the JSON Schemas of ``msg_schemas/``, found in every install mode), ``objects`` (the
object a document names: mesh or URDF file, scale, piece rules, link), ``check`` (is this grasp
form-closure? and the faces listing), ``plan`` (request document -> ``Problem`` ->
``synthesis.solve`` -> result document; the two directions are ``request_problem`` and
``result_document``), ``cli``. The top of the core: may import every wing.
``formclosure_ros`` uses this wing and ``formclosure_core``'s public names only.
"""

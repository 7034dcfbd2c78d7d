"""
The object: mesh files loaded and cleaned, their planar faces and frames, the object model.

``mesh_io`` (read and clean mesh files), ``urdf`` (a URDF link's collision geometry),
``pieces`` (one rigid body from a file's pieces: union, slits closed, shells), ``faces`` (planar
faces, their lambda frames and polygon tests), ``face_sampling`` (quasi-random points in a face),
``object_model`` (the object: mesh, faces, centre of mass, characteristic length L),
``mesh_cache`` (loaded objects by file, confined file access), ``vectors`` (small vector
kernels). Imports only the base modules (``problem``, ``errors``,
``tolerances``, ``limits``); no other wing.
"""

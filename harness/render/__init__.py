"""Pictures and videos of the harness's scenes: episodes replayed from a campaign, the force
and the deviation drawn in the scene, deviation polytopes at the tool point.

Nothing else in the harness imports this package: a campaign never needs an OpenGL context.
Its modules import OpenGL only when a picture is asked for (:mod:`harness.render.backend`),
and then say in one line, as a :class:`~harness.render.backend.RendererUnavailableError`, when no
renderer can run here.
"""

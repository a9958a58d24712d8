"""The one base of the project's input errors: what a user gave (a file, a key, a value) is wrong."""

from __future__ import annotations


class InputError(ValueError):
    """Bad input: a scene, a method parameter, a study config, a cluster address or a results folder.

    Its message names the file, key or value. The command line prints it as one line and exits with status 2;
    any other exception is a fault of the program (a traceback and status 1). Each stage's own input error
    (`jaxss.scene.SceneError`, `jaxss.sampling.ParamError`, `jaxss.study.ConfigError`,
    `jaxss.study.ClusterError`, `jaxss.study.ReportError`) derives from it.
    """

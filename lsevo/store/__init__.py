"""Storage: results directories written atomically and readable without JAX.

files        atomic writes, JSON without NaN, ExperimentError
results      an experiment's manifest and Parquet evaluations; loading one or several directories
directory    the resumable-directory protocol: the lock, the manifest, commit records, repair
checkpoint   an experiment's checkpoints (learner states as numpy arrays), verified on resume
generations  an evolution's generation records, verified on resume
"""

# The numba kernels (the remesher's, path straightening's), compiled once before the jobs that
# use them: a fresh checkout has no numba cache, and every job that reached a kernel first
# would compile it again (half a minute each). This job runs first, beside the data set's
# generation (facegeo.workflow.schedule), compiles each kernel module under a lock
# (facegeo.core.jit) that jobs importing it meanwhile wait for, and writes results/kernels.json
# (the modules, the numba version; its log says which it compiled and which it found compiled). Its inputs are the kernel sources, so that a changed kernel runs it
# again. Nothing depends on it: without it each job compiles what it needs.


rule kernels:
    input:
        sources=fgbatch.kernel_sources(),
    output:
        json="results/kernels.json",
    log:
        "logs/kernels.log",
    benchmark:
        "benchmarks/kernels.tsv"
    priority: PRIORITY["kernels"]
    params:
        bounds=ANY_REFINE,
        decimate=ANY_DENSE,
        elastic=ANY_RADIAL,
    script:
        "../scripts/kernels.py"

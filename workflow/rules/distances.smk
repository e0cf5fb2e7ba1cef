# Geodesic distances in the face space H between all pairs of scans, in blocks of rows and
# columns (upper triangle; block size: distance.block_size), gathered into
# <rr>/distances.zarr (total and the three parts) and, with config pairs_csv, <rr>/distances.csv.


rule distance_block:
    input:
        unpack(input_run_common),
    output:
        block="{rr}/distances/blocks/{row}_{col}.npz",
    log:
        "logs/{rr}/distances/{row}_{col}.log",
    benchmark:
        "benchmarks/{rr}/distances/{row}_{col}.tsv"
    priority: PRIORITY["distance_block"]
    threads: 1
    params:
        rows=params_distance_rows,
        cols=params_distance_cols,
        weights=stage_param("run", "distance", "weights"),
        geodesic=stage_param("run", "geodesic"),
    script:
        "../scripts/distance_block.py"


rule distance_gather:
    input:
        blocks=input_distance_blocks,
        scans=accepted_path,
        table=scans_path,
    output:
        **pairs_csv_output("{rr}/distances.csv"),
        store=directory("{rr}/distances.zarr"),
    log:
        "logs/{rr}/distance_gather.log",
    benchmark:
        "benchmarks/{rr}/distance_gather.tsv"
    priority: PRIORITY["distance_gather"]
    params:
        options=params_distance_options,
    script:
        "../scripts/gather_matrix.py"


# distance.mode refine (facegeo.workflow.refinement), for {matrix} = distances (the paper's
# weights) and distances_fitted (the fitted metric): the bounds of every pair in one job, a
# plan of the pairs to refine (a checkpoint: its chunks of at most distance.refine_pairs
# pairs), one job per chunk, then the refinement, whose block over all scans the gather above
# turns into the store and CSV; refined.csv and record.json list and count the refined pairs.


wildcard_constraints:
    matrix="distances|distances_fitted",
    chunk="[0-9]+",


rule distance_bounds:
    input:
        unpack(input_refine_common),
    output:
        bounds="{rr}/{matrix}/refine/bounds.npz",
    log:
        "logs/{rr}/{matrix}/refine/bounds.log",
    benchmark:
        "benchmarks/{rr}/{matrix}/refine/bounds.tsv"
    threads: shared_threads(8, workflow.resource_settings.cores)  # facegeo.workflow.schedule
    params:
        weights=stage_param("run", "distance", "weights"),
        geodesic=stage_param("run", "geodesic"),
    script:
        "../scripts/distance_bounds.py"


checkpoint distance_refine_plan:
    input:
        unpack(input_refine_decisions),
        bounds="{rr}/{matrix}/refine/bounds.npz",
    output:
        plan="{rr}/{matrix}/refine/plan.npz",
    log:
        "logs/{rr}/{matrix}/refine/plan.log",
    benchmark:
        "benchmarks/{rr}/{matrix}/refine/plan.tsv"
    params:
        gallery_expression=stage_param("run", "recognition", "gallery_expression"),
        far_target=stage_param("run", "recognition", "far_target"),
        chunk=params_refine_pairs,
    script:
        "../scripts/distance_refine_plan.py"


rule distance_refine_chunk:
    input:
        unpack(input_refine_common),
        plan="{rr}/{matrix}/refine/plan.npz",
    output:
        chunk="{rr}/{matrix}/refine/chunks/{chunk}.npz",
    log:
        "logs/{rr}/{matrix}/refine/chunks/{chunk}.log",
    benchmark:
        "benchmarks/{rr}/{matrix}/refine/chunks/{chunk}.tsv"
    threads: 1
    params:
        chunk=params_refine_pairs,
        weights=stage_param("run", "distance", "weights"),
        geodesic=stage_param("run", "geodesic"),
    script:
        "../scripts/distance_refine_chunk.py"


rule distance_refine_gather:
    input:
        unpack(input_refine_decisions),
        bounds="{rr}/{matrix}/refine/bounds.npz",
        chunks=input_refine_chunks,
    output:
        block="{rr}/{matrix}/refine/matrix.npz",
        pairs="{rr}/{matrix}/refine/refined.csv",
        record="{rr}/{matrix}/refine/record.json",
    log:
        "logs/{rr}/{matrix}/refine/gather.log",
    benchmark:
        "benchmarks/{rr}/{matrix}/refine/gather.tsv"
    params:
        gallery_expression=stage_param("run", "recognition", "gallery_expression"),
        far_target=stage_param("run", "recognition", "far_target"),
        weights=stage_param("run", "distance", "weights"),
        geodesic=stage_param("run", "geodesic"),
    script:
        "../scripts/distance_refine_gather.py"

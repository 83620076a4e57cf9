# Stage 4: pseudo labels for every variant of the experiment matrix (architecture sections 5 and 7),
# their quality against the truth, their exports, the label figures and the network inputs.


# One job per variant and sequence; or labels.chunks parts of its frames (scatter), joined into
# labels.npz (gather): the same bytes, since each frame's labels depend on that frame alone.
if config["labels"]["chunks"] == 1:

    rule render_labels:
        input:
            drive="results/drives/{seq}",
            map="results/{seq}/map.parquet",
            detections="results/{seq}/detections.parquet",
            poses="results/{seq}/poses.parquet",
            split="results/{seq}/split.parquet",
        output:
            "results/labels/{variant}/{seq}/labels.npz",
        log:
            "results/logs/render_labels/{variant}/{seq}.log",
        benchmark:
            "results/benchmarks/render_labels/{variant}/{seq}.tsv"
        conda:
            ENV
        resources:
            mem_mb=mem_mb_of("render_labels"),
            runtime=runtime_of("render_labels"),
        params:
            labels=targets.label_params(config),
        script:
            "../scripts/render_labels.py"

else:

    scattergather:
        render=config["labels"]["chunks"],

    rule render_labels_part:
        input:
            drive="results/drives/{seq}",
            map="results/{seq}/map.parquet",
            detections="results/{seq}/detections.parquet",
            poses="results/{seq}/poses.parquet",
            split="results/{seq}/split.parquet",
        output:
            temp("results/labels/{variant}/{seq}/parts/{scatteritem}.npz"),
        log:
            "results/logs/render_labels_part/{variant}/{seq}/{scatteritem}.log",
        benchmark:
            "results/benchmarks/render_labels_part/{variant}/{seq}/{scatteritem}.tsv"
        conda:
            ENV
        resources:
            mem_mb=mem_mb_of("render_labels_part"),
            runtime=runtime_of("render_labels_part"),
        params:
            labels=targets.label_params(config),
        script:
            "../scripts/render_labels.py"

    rule join_labels:
        input:
            drive="results/drives/{seq}",
            split="results/{seq}/split.parquet",
            parts=gather.render(
                "results/labels/{{variant}}/{{seq}}/parts/{scatteritem}.npz"
            ),
        output:
            "results/labels/{variant}/{seq}/labels.npz",
        log:
            "results/logs/join_labels/{variant}/{seq}.log",
        benchmark:
            "results/benchmarks/join_labels/{variant}/{seq}.tsv"
        conda:
            ENV
        resources:
            mem_mb=mem_mb_of("join_labels"),
            runtime=runtime_of("join_labels"),
        script:
            "../scripts/join_labels.py"


rule label_quality:
    input:
        drive="results/drives/{seq}",
        labels="results/labels/{variant}/{seq}/labels.npz",
        poses="results/{seq}/poses.parquet",
    output:
        "results/labels/{variant}/{seq}/quality.json",
    log:
        "results/logs/label_quality/{variant}/{seq}.log",
    benchmark:
        "results/benchmarks/label_quality/{variant}/{seq}.tsv"
    conda:
        ENV
    resources:
        mem_mb=mem_mb_of("label_quality"),
        runtime=runtime_of("label_quality"),
    params:
        panoptic_min_points=config["labels"]["panoptic_min_points"],
    script:
        "../scripts/label_quality.py"


rule label_table:
    input:
        quality=expand(
            "results/labels/{variant}/{seq}/quality.json",
            variant=config["labels"]["variants"],
            seq=targets.simulated_sequences(config),
        ),
    output:
        csv=report(
            "results/tables/label_quality.csv",
            caption="../report/label_quality.rst",
            category="Labels",
        ),
        md="results/tables/label_quality.md",
    log:
        "results/logs/label_table.log",
    benchmark:
        "results/benchmarks/label_table.tsv"
    conda:
        ENV
    resources:
        mem_mb=mem_mb_of("label_table"),
        runtime=runtime_of("label_table"),
    script:
        "../scripts/label_table.py"


rule label_breakdown:
    input:
        drive="results/drives/{seq}",
        labels="results/labels/{variant}/{seq}/labels.npz",
        map="results/{seq}/map.parquet",
        errors="results/{seq}/map_quality_errors.parquet",
        poses="results/{seq}/poses.parquet",
    output:
        distance="results/labels/{variant}/{seq}/breakdown_distance.parquet",
        losses="results/labels/{variant}/{seq}/breakdown_losses.parquet",
    log:
        "results/logs/label_breakdown/{variant}/{seq}.log",
    benchmark:
        "results/benchmarks/label_breakdown/{variant}/{seq}.tsv"
    conda:
        ENV
    resources:
        mem_mb=mem_mb_of("label_breakdown"),
        runtime=runtime_of("label_breakdown"),
    params:
        labels=targets.label_params(config),
        bin_m=config["evaluation"]["breakdown_bin_m"],
        bins=config["evaluation"]["breakdown_bins"],
    script:
        "../scripts/label_breakdown.py"


rule label_breakdown_table:
    input:
        distance=expand(
            "results/labels/{variant}/{seq}/breakdown_distance.parquet",
            variant=config["evaluation"]["breakdown_variants"],
            seq=targets.simulated_sequences(config),
        ),
        losses=expand(
            "results/labels/{variant}/{seq}/breakdown_losses.parquet",
            variant=config["evaluation"]["breakdown_variants"],
            seq=targets.simulated_sequences(config),
        ),
    output:
        distance_csv=report(
            "results/tables/label_by_distance.csv",
            caption="../report/label_breakdown.rst",
            category="Labels",
        ),
        distance_md="results/tables/label_by_distance.md",
        losses_csv=report(
            "results/tables/label_losses.csv",
            caption="../report/label_breakdown.rst",
            category="Labels",
        ),
        losses_md="results/tables/label_losses.md",
        objects_csv="results/tables/label_loss_objects.csv",
        objects_md="results/tables/label_loss_objects.md",
        figure=report(
            "results/figures/label_breakdown.png",
            caption="../report/label_breakdown.rst",
            category="Labels",
        ),
    log:
        "results/logs/label_breakdown_table.log",
    benchmark:
        "results/benchmarks/label_breakdown_table.tsv"
    conda:
        ENV
    resources:
        mem_mb=mem_mb_of("label_breakdown_table"),
        runtime=runtime_of("label_breakdown_table"),
    script:
        "../scripts/label_breakdown_table.py"


rule export_labels:
    input:
        drive="results/drives/{seq}",
        labels="results/labels/{variant}/{seq}/labels.npz",
    output:
        directory("results/exports/{variant}/{seq}"),
    log:
        "results/logs/export_labels/{variant}/{seq}.log",
    benchmark:
        "results/benchmarks/export_labels/{variant}/{seq}.tsv"
    conda:
        ENV
    resources:
        mem_mb=mem_mb_of("export_labels"),
        runtime=runtime_of("export_labels"),
    script:
        "../scripts/export_labels.py"


rule label_figures:
    input:
        unpack(label_figure_inputs),
    output:
        overlay=report(
            "results/figures/label_overlays.png",
            caption="../report/label_overlays.rst",
            category="Labels",
        ),
        sizes=report(
            "results/figures/instance_size_vs_distance.png",
            caption="../report/instance_sizes.rst",
            category="Labels",
        ),
    log:
        "results/logs/label_figures.log",
    benchmark:
        "results/benchmarks/label_figures.tsv"
    conda:
        ENV
    resources:
        mem_mb=mem_mb_of("label_figures"),
        runtime=runtime_of("label_figures"),
    script:
        "../scripts/label_figures.py"


rule network_inputs:
    input:
        drive="results/drives/{seq}",
        poses="results/{seq}/poses.parquet",
        split="results/{seq}/split.parquet",
    output:
        "results/inputs/{mc}/{seq}/inputs.npz",
    log:
        "results/logs/network_inputs/{mc}/{seq}.log",
    benchmark:
        "results/benchmarks/network_inputs/{mc}/{seq}.tsv"
    conda:
        ENV
    resources:
        mem_mb=mem_mb_of("network_inputs"),
        runtime=runtime_of("network_inputs"),
    script:
        "../scripts/network_inputs.py"

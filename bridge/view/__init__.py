"""``survnet view``: watch a run in the browser (replay, live), or export it as a video.

* :mod:`bridge.view.payload`: a run folder (trajectories.npz + metrics.csv) -> the page's data (pure);
* :mod:`bridge.view.page`: that data -> one self-contained HTML file (no CDN, works from disk);
* :mod:`bridge.view.live`: a non-blocking publisher serving the same page for a running run;
* :mod:`bridge.view.export`: the same picture as an MP4 (ffmpeg) or GIF (matplotlib animation).
"""

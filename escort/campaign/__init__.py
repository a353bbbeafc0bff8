"""Measured safety at scale: random scenes inside stated envelopes, run on Dask, judged
exactly (docs/campaign.md).

- :mod:`~escort.campaign.envelope`: the scene families (``feasible``, ``stress``);
- :mod:`~escort.campaign.generator`: the seeded generator of ordinary scenario files
  (:mod:`~escort.campaign.layout` for the robots, :mod:`~escort.campaign.obstacles` for the
  obstacles, :mod:`~escort.campaign.physics` for torque limits and escape accelerations);
- :mod:`~escort.campaign.spec`: campaign files;
- :mod:`~escort.campaign.worker`: one scene, run from its text, isolated and timed out;
- :mod:`~escort.campaign.outcome`: a run's result and its failure categories;
- :mod:`~escort.campaign.execute`: the campaign on a Dask cluster, resumable;
- :mod:`~escort.campaign.results`, :mod:`~escort.campaign.intervals`,
  :mod:`~escort.campaign.page`: tables, confidence intervals and the HTML page.
"""

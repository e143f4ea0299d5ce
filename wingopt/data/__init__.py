"""The database's domain rules, as plain functions: validating solver tables and mapping
Tornado's signs (``ingest``), and the partitions and structured-OOD categories (``split``)."""

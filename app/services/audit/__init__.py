"""The compensation audit log's write side: a durable spool (:mod:`.spool`) and the
summaries batches are audited with (:mod:`.batch`)."""

from app.services.audit.batch import BatchAudit, batch_audit
from app.services.audit.spool import AuditSpool, decode_entry, encode_entry

__all__ = ["AuditSpool", "BatchAudit", "batch_audit", "decode_entry", "encode_entry"]

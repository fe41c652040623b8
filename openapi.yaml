openapi: 3.1.0
info:
  title: robopcs
  description: 'Position compensation for industrial robots.


    Lengths in mm, angles in degrees, poses `{x, y, z, a, b, c}` with KUKA A, B, C =

    intrinsic Z-Y''-X''''. Every `/api/v1` route needs an `X-API-Key` header. Errors are

    `application/problem+json` (RFC 9457).

    '
  version: 0.1.0
paths:
  /api/v1/robots/{robot_id}/compensate:
    post:
      tags:
      - compensation
      summary: Compensate
      description: 'Desired TCP frame in, frame to command out, solved in the caller''s configuration

        (``joints_hint``, else ``status``/``turn``, else the branch nearest the model''s training

        data); 422 with a ``code`` when refused. The answer names the joints and S/T it was

        solved in.'
      operationId: compensate
      security:
      - APIKeyHeader: []
      parameters:
      - name: robot_id
        in: path
        required: true
        schema:
          type: integer
          maximum: 2147483647
          minimum: 1
          title: Robot Id
      requestBody:
        required: true
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/CompensateRequest'
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/CompensateOut'
        '401':
          description: Unauthorized
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '403':
          description: Forbidden
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '404':
          description: Not Found
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '409':
          description: Conflict
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '413':
          description: Request Entity Too Large
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '415':
          description: Unsupported Media Type
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '422':
          description: Unprocessable Entity
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '503':
          description: Service Unavailable
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '429':
          description: 'Too Many Requests: this API key''s rate limit is exhausted (see Retry-After)'
          headers:
            Retry-After:
              description: seconds to wait
              schema:
                type: integer
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
  /api/v1/robots/{robot_id}/compensate/batch:
    post:
      tags:
      - compensation
      summary: Compensate Batch
      description: 'One result per item, in order, each solved in its own configuration (an item is a

        pose or ``{pose, joints_hint?, status?, turn?}``); a refused item gets an error entry,

        not a guess.'
      operationId: compensate_batch
      security:
      - APIKeyHeader: []
      parameters:
      - name: robot_id
        in: path
        required: true
        schema:
          type: integer
          maximum: 2147483647
          minimum: 1
          title: Robot Id
      requestBody:
        required: true
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/BatchRequest'
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/BatchOut'
        '401':
          description: Unauthorized
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '403':
          description: Forbidden
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '404':
          description: Not Found
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '409':
          description: Conflict
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '413':
          description: Request Entity Too Large
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '415':
          description: Unsupported Media Type
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '422':
          description: Unprocessable Entity
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '503':
          description: Service Unavailable
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '429':
          description: 'Too Many Requests: this API key''s rate limit is exhausted (see Retry-After)'
          headers:
            Retry-After:
              description: seconds to wait
              schema:
                type: integer
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
  /api/v1/robots/{robot_id}/compensation-settings:
    get:
      tags:
      - compensation
      summary: Get Compensation Settings
      description: 'The robot''s compensation settings: ``tolerance_mm`` (null, the default: off) and

        per-region overrides.'
      operationId: get_compensation_settings
      security:
      - APIKeyHeader: []
      parameters:
      - name: robot_id
        in: path
        required: true
        schema:
          type: integer
          maximum: 2147483647
          minimum: 1
          title: Robot Id
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/CompensationSettingsOut'
        '401':
          description: Unauthorized
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '403':
          description: Forbidden
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '404':
          description: Not Found
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '409':
          description: Conflict
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '413':
          description: Request Entity Too Large
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '415':
          description: Unsupported Media Type
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '422':
          description: Unprocessable Entity
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '503':
          description: Service Unavailable
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
    put:
      tags:
      - compensation
      summary: Put Compensation Settings
      description: 'Replace the robot''s compensation settings (updated in place, no new robot version);

        every replica applies them within the active-model TTL. An answer whose ``bound_95_mm``

        exceeds its tolerance is refused with ``uncertain``.'
      operationId: put_compensation_settings
      security:
      - APIKeyHeader: []
      parameters:
      - name: robot_id
        in: path
        required: true
        schema:
          type: integer
          maximum: 2147483647
          minimum: 1
          title: Robot Id
      requestBody:
        required: true
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/CompensationSettingsIn'
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/CompensationSettingsOut'
        '401':
          description: Unauthorized
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '403':
          description: Forbidden
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '404':
          description: Not Found
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '409':
          description: Conflict
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '413':
          description: Request Entity Too Large
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '415':
          description: Unsupported Media Type
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '422':
          description: Unprocessable Entity
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '503':
          description: Service Unavailable
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
  /api/v1/audit:
    get:
      tags:
      - compensation
      summary: Audit
      description: The compensation audit log, newest first (pending spool entries are flushed first).
      operationId: list_audit
      security:
      - APIKeyHeader: []
      parameters:
      - name: robot_id
        in: query
        required: false
        schema:
          anyOf:
          - type: integer
            maximum: 2147483647
            minimum: 1
          - type: 'null'
          title: Robot Id
      - name: since
        in: query
        required: false
        schema:
          anyOf:
          - type: string
            format: date-time
          - type: 'null'
          title: Since
      - name: offset
        in: query
        required: false
        schema:
          type: integer
          maximum: 2147483647
          minimum: 0
          default: 0
          title: Offset
      - name: limit
        in: query
        required: false
        schema:
          type: integer
          maximum: 1000
          minimum: 1
          default: 100
          title: Limit
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/AuditPage'
        '401':
          description: Unauthorized
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '403':
          description: Forbidden
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '404':
          description: Not Found
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '409':
          description: Conflict
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '413':
          description: Request Entity Too Large
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '415':
          description: Unsupported Media Type
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '422':
          description: Unprocessable Entity
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '503':
          description: Service Unavailable
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
    delete:
      tags:
      - compensation
      summary: Prune Audit
      description: 'Retention: delete entries older than ``before`` (admin only; nobody may edit one).


        The prune is itself recorded in the audit log, in the same transaction as the deletion,

        so the log always says who removed what.'
      operationId: prune_audit
      security:
      - APIKeyHeader: []
      parameters:
      - name: before
        in: query
        required: true
        schema:
          type: string
          format: date-time
          description: delete entries recorded before this instant
          title: Before
        description: delete entries recorded before this instant
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/AuditPruneOut'
        '401':
          description: Unauthorized
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '403':
          description: Forbidden
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '404':
          description: Not Found
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '409':
          description: Conflict
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '413':
          description: Request Entity Too Large
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '415':
          description: Unsupported Media Type
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '422':
          description: Unprocessable Entity
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '503':
          description: Service Unavailable
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
  /api/v1/pcs/840d/{robot_id}/settings:
    get:
      tags:
      - sinumerik-840d
      summary: Get Settings
      description: 'The robot''s 840D settings; ``configured: false`` and the documented defaults (ORIRPY,

        A2 B2 C2, KUKA X -> NC Z, MD21102 = 0, G17, WCS = base, R100..R155, ``H10=<id>`` /

        ``; PCS``, no tool map) when unset.'
      operationId: get_840d_settings
      security:
      - APIKeyHeader: []
      parameters:
      - name: robot_id
        in: path
        required: true
        schema:
          type: integer
          maximum: 2147483647
          minimum: 1
          title: Robot Id
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/PcsSettingsOut'
        '401':
          description: Unauthorized
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '403':
          description: Forbidden
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '404':
          description: Not Found
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '409':
          description: Conflict
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '413':
          description: Request Entity Too Large
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '415':
          description: Unsupported Media Type
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '422':
          description: Unprocessable Entity
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '503':
          description: Service Unavailable
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
    put:
      tags:
      - sinumerik-840d
      summary: Put Settings
      description: Replace the robot's 840D settings (omitted parts take their defaults).
      operationId: put_840d_settings
      security:
      - APIKeyHeader: []
      parameters:
      - name: robot_id
        in: path
        required: true
        schema:
          type: integer
          maximum: 2147483647
          minimum: 1
          title: Robot Id
      requestBody:
        required: true
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/PcsSettingsIn'
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/PcsSettingsOut'
        '401':
          description: Unauthorized
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '403':
          description: Forbidden
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '404':
          description: Not Found
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '409':
          description: Conflict
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '413':
          description: Request Entity Too Large
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '415':
          description: Unsupported Media Type
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '422':
          description: Unprocessable Entity
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '503':
          description: Service Unavailable
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
  /api/v1/pcs/840d/{robot_id}/exchange:
    post:
      tags:
      - sinumerik-840d
      summary: Exchange
      description: 'One R block in, exactly the R values to write back out (write them in the given order:

        R[B+0] comes last).


        Always 200 for a block: a refusal (-1..-14), a protocol error of the block itself (bad

        handshake -20, missing slot -21, NaN or a non-number -22, sequence/epoch -23, point id

        -24, bad key -25, layout version -26, STAT/TU/flags -27) and a robopcs failure (-99) are

        answered with the negative code in R[B+0] and R[B+15] and the echoed epoch and sequence

        (R[B+36], R[B+37]), so the NC program can branch; the reason is in ``detail`` and in the

        audit log. HTTP errors only for what no NC block causes: 401/403,

        an unknown robot (404), a body that is not ``{"r": map or list}`` (422).'
      operationId: exchange_840d
      security:
      - APIKeyHeader: []
      parameters:
      - name: robot_id
        in: path
        required: true
        schema:
          type: integer
          maximum: 2147483647
          minimum: 1
          title: Robot Id
      requestBody:
        required: true
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/ExchangeRequest'
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ExchangeOut'
        '401':
          description: Unauthorized
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '403':
          description: Forbidden
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '404':
          description: Not Found
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '409':
          description: Conflict
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '413':
          description: Request Entity Too Large
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '415':
          description: Unsupported Media Type
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '422':
          description: Unprocessable Entity
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '503':
          description: Service Unavailable
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
  /api/v1/pcs/840d/{robot_id}/nc-programs/compensate:
    post:
      tags:
      - sinumerik-840d
      summary: Compensate Program
      description: 'Rewrite the lines marked ``H10=<id>`` (or ``; PCS``) with compensated coordinates.


        Body: the program as ``text/plain`` (charset from the header, default UTF-8) or JSON

        ``{"program": ..., "decimals": 3}``. Every byte outside the rewritten words is kept; each

        marked line has a report entry (a refused point keeps its text and names the code; a

        construct the rewriter cannot resolve exactly is ``unresolved_construct`` with

        ``construct`` naming it). 422 with a code when no model can answer at all

        (``no_active_model``). Caps (413 naming ``body.program``): bytes, lines, marked lines;

        a block with more words than an 840D block can hold is 422. Programs run in a small pool

        of their own with a time budget: 503 with Retry-After when it is full

        (``nc_pool_busy``) or the program is over budget (``time_budget_exceeded``).'
      operationId: compensate_nc_program
      security:
      - APIKeyHeader: []
      parameters:
      - name: robot_id
        in: path
        required: true
        schema:
          type: integer
          maximum: 2147483647
          minimum: 1
          title: Robot Id
      - name: decimals
        in: query
        required: false
        schema:
          type: integer
          maximum: 9
          minimum: 0
          description: text/plain only
          default: 3
          title: Decimals
        description: text/plain only
      - name: angle_decimals
        in: query
        required: false
        schema:
          anyOf:
          - type: integer
            maximum: 9
            minimum: 0
          - type: 'null'
          description: text/plain only
          title: Angle Decimals
        description: text/plain only
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/NcCompensateOut'
        '401':
          description: Unauthorized
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '403':
          description: Forbidden
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '404':
          description: Not Found
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '409':
          description: the model is not ready
        '413':
          description: program over the byte, line or marked-line cap
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '415':
          description: Unsupported Media Type
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '422':
          description: Unprocessable Entity
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '503':
          description: NC-program pool busy, or the program over its time budget
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
      requestBody:
        required: true
        content:
          application/json:
            schema:
              $defs:
                PoseIn:
                  additionalProperties: false
                  description: 'A pose given as input (a tool, a base frame, a region centre, a target):
                    position

                    bounded by :data:`MAX_LENGTH_MM`. ``Pose`` itself stays unbounded for answers (a forward

                    kinematics result may lie farther out than any input).'
                  properties:
                    x:
                      maximum: 1000000.0
                      minimum: -1000000.0
                      title: X
                      type: number
                    y:
                      maximum: 1000000.0
                      minimum: -1000000.0
                      title: Y
                      type: number
                    z:
                      maximum: 1000000.0
                      minimum: -1000000.0
                      title: Z
                      type: number
                    a:
                      default: 0.0
                      title: A
                      type: number
                    b:
                      default: 0.0
                      title: B
                      type: number
                    c:
                      default: 0.0
                      title: C
                      type: number
                  required:
                  - x
                  - y
                  - z
                  title: PoseIn
                  type: object
              additionalProperties: false
              properties:
                program:
                  description: 'MPF/SPF text: at most 8388608 bytes (UTF-8), 200000 lines, 256 words per
                    block and 10000 marked lines (413 above, 422 for a longer block)'
                  title: Program
                  type: string
                decimals:
                  default: 3
                  description: decimals of rewritten X, Y, Z
                  maximum: 9
                  minimum: 0
                  title: Decimals
                  type: integer
                angle_decimals:
                  anyOf:
                  - maximum: 9
                    minimum: 0
                    type: integer
                  - type: 'null'
                  description: 'default: decimals'
                  title: Angle Decimals
                base_T_wcs:
                  anyOf:
                  - $ref: '#/$defs/PoseIn'
                  - type: 'null'
                  description: 'default: the robot''s setting'
                model_id:
                  anyOf:
                  - maximum: 2147483647
                    minimum: 1
                    type: integer
                  - type: 'null'
                  description: 'default: the robot''s active model'
                  title: Model Id
              required:
              - program
              title: NcCompensateRequest
              type: object
          text/plain:
            schema:
              type: string
              format: binary
            example: 'N10 G90 G54 ORIRPY

              N20 G1 X=10 Y=20 Z=30 A2=0 B2=0 C2=0 H10=1

              '
  /health:
    get:
      tags:
      - operations
      summary: Health
      description: '``status`` ok when the database answers; 503 (still JSON) when it does not. Stale

        active models are listed but do not make the service unready.'
      operationId: health
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Health'
        '401':
          description: Unauthorized
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '403':
          description: Forbidden
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '404':
          description: Not Found
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '409':
          description: Conflict
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '413':
          description: Request Entity Too Large
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '415':
          description: Unsupported Media Type
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '422':
          description: Unprocessable Entity
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '503':
          description: Service Unavailable
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Health'
  /metrics:
    get:
      tags:
      - operations
      summary: Metrics
      description: Prometheus text exposition.
      operationId: metrics
      responses:
        '200':
          description: Successful Response
        '401':
          description: Unauthorized
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '403':
          description: Forbidden
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '404':
          description: Not Found
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '409':
          description: Conflict
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '413':
          description: Request Entity Too Large
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '415':
          description: Unsupported Media Type
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '422':
          description: Unprocessable Entity
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '503':
          description: Service Unavailable
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
  /api/v1/api-keys:
    get:
      tags:
      - auth
      summary: List Keys
      operationId: list_api_keys
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                items:
                  $ref: '#/components/schemas/KeyOut'
                type: array
                title: Response List Api Keys
        '401':
          description: Unauthorized
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '403':
          description: Forbidden
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '404':
          description: Not Found
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '409':
          description: Conflict
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '413':
          description: Request Entity Too Large
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '415':
          description: Unsupported Media Type
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '422':
          description: Unprocessable Entity
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '503':
          description: Service Unavailable
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
      security:
      - APIKeyHeader: []
    post:
      tags:
      - auth
      summary: Create Key
      operationId: create_api_key
      requestBody:
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/KeyCreate'
        required: true
      responses:
        '201':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/KeyCreated'
        '401':
          description: Unauthorized
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '403':
          description: Forbidden
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '404':
          description: Not Found
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '409':
          description: Conflict
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '413':
          description: Request Entity Too Large
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '415':
          description: Unsupported Media Type
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '422':
          description: Unprocessable Entity
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '503':
          description: Service Unavailable
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
      security:
      - APIKeyHeader: []
  /api/v1/api-keys/{key_id}:
    delete:
      tags:
      - auth
      summary: Revoke Key
      operationId: revoke_api_key
      security:
      - APIKeyHeader: []
      parameters:
      - name: key_id
        in: path
        required: true
        schema:
          type: integer
          maximum: 2147483647
          minimum: 1
          title: Key Id
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/KeyOut'
        '401':
          description: Unauthorized
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '403':
          description: Forbidden
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '404':
          description: Not Found
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '409':
          description: Conflict
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '413':
          description: Request Entity Too Large
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '415':
          description: Unsupported Media Type
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '422':
          description: Unprocessable Entity
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '503':
          description: Service Unavailable
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
  /api/v1/robot-presets:
    get:
      tags:
      - robots
      summary: List Presets
      operationId: list_presets
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                items:
                  $ref: '#/components/schemas/PresetOut'
                type: array
                title: Response List Presets
        '401':
          description: Unauthorized
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '403':
          description: Forbidden
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '404':
          description: Not Found
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '409':
          description: Conflict
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '413':
          description: Request Entity Too Large
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '415':
          description: Unsupported Media Type
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '422':
          description: Unprocessable Entity
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '503':
          description: Service Unavailable
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
      security:
      - APIKeyHeader: []
  /api/v1/robots:
    get:
      tags:
      - robots
      summary: List Robots
      operationId: list_robots
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                items:
                  $ref: '#/components/schemas/RobotOut'
                type: array
                title: Response List Robots
        '401':
          description: Unauthorized
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '403':
          description: Forbidden
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '404':
          description: Not Found
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '409':
          description: Conflict
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '413':
          description: Request Entity Too Large
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '415':
          description: Unsupported Media Type
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '422':
          description: Unprocessable Entity
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '503':
          description: Service Unavailable
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
      security:
      - APIKeyHeader: []
    post:
      tags:
      - robots
      summary: Create Robot
      operationId: create_robot
      requestBody:
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/RobotCreate'
        required: true
      responses:
        '201':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/RobotOut'
        '401':
          description: Unauthorized
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '403':
          description: Forbidden
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '404':
          description: Not Found
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '409':
          description: Conflict
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '413':
          description: Request Entity Too Large
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '415':
          description: Unsupported Media Type
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '422':
          description: Unprocessable Entity
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '503':
          description: Service Unavailable
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
      security:
      - APIKeyHeader: []
  /api/v1/robots/{robot_id}:
    get:
      tags:
      - robots
      summary: Get Robot
      operationId: get_robot
      security:
      - APIKeyHeader: []
      parameters:
      - name: robot_id
        in: path
        required: true
        schema:
          type: integer
          maximum: 2147483647
          minimum: 1
          title: Robot Id
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/RobotOut'
        '401':
          description: Unauthorized
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '403':
          description: Forbidden
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '404':
          description: Not Found
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '409':
          description: Conflict
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '413':
          description: Request Entity Too Large
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '415':
          description: Unsupported Media Type
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '422':
          description: Unprocessable Entity
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '503':
          description: Service Unavailable
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
  /api/v1/robots/{robot_id}/base-frame:
    post:
      tags:
      - robots
      summary: Set Base Frame
      operationId: set_base_frame
      security:
      - APIKeyHeader: []
      parameters:
      - name: robot_id
        in: path
        required: true
        schema:
          type: integer
          maximum: 2147483647
          minimum: 1
          title: Robot Id
      requestBody:
        required: true
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/BaseFrameCreate'
      responses:
        '201':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/BaseFrameOut'
        '401':
          description: Unauthorized
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '403':
          description: Forbidden
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '404':
          description: Not Found
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '409':
          description: Conflict
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '413':
          description: Request Entity Too Large
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '415':
          description: Unsupported Media Type
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '422':
          description: Unprocessable Entity
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '503':
          description: Service Unavailable
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
  /api/v1/robots/{robot_id}/tcp-calibrations:
    post:
      tags:
      - robots
      summary: Tcp Calibration
      description: 'XYZ 4-point TCP calibration (ELM paper); computes only: enter the tool on the

        controller, then create the robot version that matches it.'
      operationId: tcp_calibration
      security:
      - APIKeyHeader: []
      parameters:
      - name: robot_id
        in: path
        required: true
        schema:
          type: integer
          maximum: 2147483647
          minimum: 1
          title: Robot Id
      requestBody:
        required: true
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/TcpCalibrationRequest'
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/TcpCalibrationOut'
        '401':
          description: Unauthorized
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '403':
          description: Forbidden
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '404':
          description: Not Found
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '409':
          description: Conflict
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '413':
          description: Request Entity Too Large
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '415':
          description: Unsupported Media Type
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '422':
          description: Unprocessable Entity
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '503':
          description: Service Unavailable
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
  /api/v1/robots/{robot_id}/base-frames:
    get:
      tags:
      - robots
      summary: List Base Frames
      operationId: list_base_frames
      security:
      - APIKeyHeader: []
      parameters:
      - name: robot_id
        in: path
        required: true
        schema:
          type: integer
          maximum: 2147483647
          minimum: 1
          title: Robot Id
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                type: array
                items:
                  $ref: '#/components/schemas/BaseFrameOut'
                title: Response List Base Frames
        '401':
          description: Unauthorized
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '403':
          description: Forbidden
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '404':
          description: Not Found
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '409':
          description: Conflict
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '413':
          description: Request Entity Too Large
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '415':
          description: Unsupported Media Type
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '422':
          description: Unprocessable Entity
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '503':
          description: Service Unavailable
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
  /api/v1/robots/{robot_id}/regions:
    post:
      tags:
      - robots
      summary: Create Region
      operationId: create_region
      security:
      - APIKeyHeader: []
      parameters:
      - name: robot_id
        in: path
        required: true
        schema:
          type: integer
          maximum: 2147483647
          minimum: 1
          title: Robot Id
      requestBody:
        required: true
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/RegionCreate'
      responses:
        '201':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/RegionOut'
        '401':
          description: Unauthorized
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '403':
          description: Forbidden
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '404':
          description: Not Found
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '409':
          description: Conflict
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '413':
          description: Request Entity Too Large
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '415':
          description: Unsupported Media Type
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '422':
          description: Unprocessable Entity
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '503':
          description: Service Unavailable
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
    get:
      tags:
      - robots
      summary: List Regions
      operationId: list_regions
      security:
      - APIKeyHeader: []
      parameters:
      - name: robot_id
        in: path
        required: true
        schema:
          type: integer
          maximum: 2147483647
          minimum: 1
          title: Robot Id
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                type: array
                items:
                  $ref: '#/components/schemas/RegionOut'
                title: Response List Regions
        '401':
          description: Unauthorized
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '403':
          description: Forbidden
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '404':
          description: Not Found
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '409':
          description: Conflict
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '413':
          description: Request Entity Too Large
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '415':
          description: Unsupported Media Type
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '422':
          description: Unprocessable Entity
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '503':
          description: Service Unavailable
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
  /api/v1/robots/{robot_id}/regions/{region_id}:
    get:
      tags:
      - robots
      summary: Get Region
      operationId: get_region
      security:
      - APIKeyHeader: []
      parameters:
      - name: robot_id
        in: path
        required: true
        schema:
          type: integer
          maximum: 2147483647
          minimum: 1
          title: Robot Id
      - name: region_id
        in: path
        required: true
        schema:
          type: integer
          maximum: 2147483647
          minimum: 1
          title: Region Id
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/RegionOut'
        '401':
          description: Unauthorized
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '403':
          description: Forbidden
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '404':
          description: Not Found
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '409':
          description: Conflict
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '413':
          description: Request Entity Too Large
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '415':
          description: Unsupported Media Type
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '422':
          description: Unprocessable Entity
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '503':
          description: Service Unavailable
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
  /api/v1/robots/{robot_id}/regions/{region_id}/tool:
    put:
      tags:
      - robots
      summary: Set Region Tool
      operationId: set_region_tool
      security:
      - APIKeyHeader: []
      parameters:
      - name: robot_id
        in: path
        required: true
        schema:
          type: integer
          maximum: 2147483647
          minimum: 1
          title: Robot Id
      - name: region_id
        in: path
        required: true
        schema:
          type: integer
          maximum: 2147483647
          minimum: 1
          title: Region Id
      requestBody:
        required: true
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/RegionToolSet'
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/RegionOut'
        '401':
          description: Unauthorized
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '403':
          description: Forbidden
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '404':
          description: Not Found
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '409':
          description: Conflict
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '413':
          description: Request Entity Too Large
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '415':
          description: Unsupported Media Type
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '422':
          description: Unprocessable Entity
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '503':
          description: Service Unavailable
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
  /api/v1/robots/{robot_id}/fk:
    post:
      tags:
      - kinematics
      summary: Fk
      operationId: forward_kinematics
      security:
      - APIKeyHeader: []
      parameters:
      - name: robot_id
        in: path
        required: true
        schema:
          type: integer
          maximum: 2147483647
          minimum: 1
          title: Robot Id
      requestBody:
        required: true
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/FKRequest'
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/FKOut'
        '401':
          description: Unauthorized
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '403':
          description: Forbidden
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '404':
          description: Not Found
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '409':
          description: Conflict
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '413':
          description: Request Entity Too Large
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '415':
          description: Unsupported Media Type
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '422':
          description: Unprocessable Entity
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '503':
          description: Service Unavailable
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
  /api/v1/robots/{robot_id}/ik:
    post:
      tags:
      - kinematics
      summary: Ik
      description: 422 with the pose index and code (unreachable, near_singularity) if any pose fails.
      operationId: inverse_kinematics
      security:
      - APIKeyHeader: []
      parameters:
      - name: robot_id
        in: path
        required: true
        schema:
          type: integer
          maximum: 2147483647
          minimum: 1
          title: Robot Id
      requestBody:
        required: true
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/IKRequest'
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/IKOut'
        '401':
          description: Unauthorized
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '403':
          description: Forbidden
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '404':
          description: Not Found
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '409':
          description: Conflict
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '413':
          description: Request Entity Too Large
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '415':
          description: Unsupported Media Type
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '422':
          description: Unprocessable Entity
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '503':
          description: Service Unavailable
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
  /api/v1/robots/{robot_id}/kinematic-calibrations:
    post:
      tags:
      - calibration
      summary: Create
      description: Queue a Levenberg-Marquardt identification of DH errors (+ base, tool).
      operationId: create_kinematic_calibration
      security:
      - APIKeyHeader: []
      parameters:
      - name: robot_id
        in: path
        required: true
        schema:
          type: integer
          maximum: 2147483647
          minimum: 1
          title: Robot Id
      requestBody:
        required: true
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/KinCalCreate'
      responses:
        '202':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/KinCalQueued'
        '401':
          description: Unauthorized
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '403':
          description: Forbidden
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '404':
          description: Not Found
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '409':
          description: Conflict
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '413':
          description: Request Entity Too Large
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '415':
          description: Unsupported Media Type
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '422':
          description: Unprocessable Entity
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '503':
          description: Service Unavailable
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '429':
          description: 'Too Many Requests: this API key''s job quota is used up (code job_quota)'
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
  /api/v1/robots/{robot_id}/kinematic-calibrations/{cal_id}:
    get:
      tags:
      - calibration
      summary: Get
      operationId: get_kinematic_calibration
      security:
      - APIKeyHeader: []
      parameters:
      - name: robot_id
        in: path
        required: true
        schema:
          type: integer
          maximum: 2147483647
          minimum: 1
          title: Robot Id
      - name: cal_id
        in: path
        required: true
        schema:
          type: integer
          maximum: 2147483647
          minimum: 1
          title: Cal Id
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/KinCalOut'
        '401':
          description: Unauthorized
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '403':
          description: Forbidden
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '404':
          description: Not Found
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '409':
          description: Conflict
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '413':
          description: Request Entity Too Large
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '415':
          description: Unsupported Media Type
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '422':
          description: Unprocessable Entity
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '503':
          description: Service Unavailable
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
  /api/v1/robots/{robot_id}/kinematic-calibrations/{cal_id}/apply:
    post:
      tags:
      - calibration
      summary: Apply
      description: A new robot version with the identified DH, base and tool (the old one stays).
      operationId: apply_kinematic_calibration
      security:
      - APIKeyHeader: []
      parameters:
      - name: robot_id
        in: path
        required: true
        schema:
          type: integer
          maximum: 2147483647
          minimum: 1
          title: Robot Id
      - name: cal_id
        in: path
        required: true
        schema:
          type: integer
          maximum: 2147483647
          minimum: 1
          title: Cal Id
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/AppliedOut'
        '401':
          description: Unauthorized
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '403':
          description: Forbidden
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '404':
          description: Not Found
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '409':
          description: Conflict
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '413':
          description: Request Entity Too Large
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '415':
          description: Unsupported Media Type
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '422':
          description: Unprocessable Entity
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '503':
          description: Service Unavailable
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
  /api/v1/robots/{robot_id}/kinematic-calibrations/{cal_id}/predict:
    post:
      tags:
      - calibration
      summary: Predict
      operationId: predict_kinematic_calibration
      security:
      - APIKeyHeader: []
      parameters:
      - name: robot_id
        in: path
        required: true
        schema:
          type: integer
          maximum: 2147483647
          minimum: 1
          title: Robot Id
      - name: cal_id
        in: path
        required: true
        schema:
          type: integer
          maximum: 2147483647
          minimum: 1
          title: Cal Id
      requestBody:
        required: true
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/JointsRequest'
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/PositionsOut'
        '401':
          description: Unauthorized
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '403':
          description: Forbidden
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '404':
          description: Not Found
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '409':
          description: Conflict
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '413':
          description: Request Entity Too Large
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '415':
          description: Unsupported Media Type
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '422':
          description: Unprocessable Entity
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '503':
          description: Service Unavailable
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
  /api/v1/robots/{robot_id}/calibration-plans:
    post:
      tags:
      - calibration
      summary: Pose Plan
      description: 'Optimal pose selection (D- or O1-optimal) for an identification campaign, computed
        in

        the request up to n x candidates = 100 000 (422 above: use ``.../calibration-plans/jobs``).'
      operationId: create_calibration_plan
      security:
      - APIKeyHeader: []
      parameters:
      - name: robot_id
        in: path
        required: true
        schema:
          type: integer
          maximum: 2147483647
          minimum: 1
          title: Robot Id
      requestBody:
        required: true
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/PosePlanRequest'
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/PosePlanOut'
        '401':
          description: Unauthorized
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '403':
          description: Forbidden
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '404':
          description: Not Found
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '409':
          description: Conflict
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '413':
          description: Request Entity Too Large
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '415':
          description: Unsupported Media Type
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '422':
          description: Unprocessable Entity
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '503':
          description: Service Unavailable
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
  /api/v1/robots/{robot_id}/calibration-plans/jobs:
    post:
      tags:
      - calibration
      summary: Queue Calibration Plan Job
      description: 'The same pose selection as a job (analysis queue), up to n x candidates = 10 000 000
        and

        the analysis time limit; poll ``GET /api/v1/analysis/jobs/{id}`` (``result`` holds the

        plan), cancel with ``DELETE`` on the same URL.'
      operationId: queue_calibration_plan_job
      security:
      - APIKeyHeader: []
      parameters:
      - name: robot_id
        in: path
        required: true
        schema:
          type: integer
          maximum: 2147483647
          minimum: 1
          title: Robot Id
      requestBody:
        required: true
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/PosePlanRequest'
      responses:
        '202':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/PlanJobQueued'
        '401':
          description: Unauthorized
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '403':
          description: Forbidden
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '404':
          description: Not Found
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '409':
          description: Conflict
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '413':
          description: Request Entity Too Large
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '415':
          description: Unsupported Media Type
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '422':
          description: Unprocessable Entity
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '503':
          description: Service Unavailable
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '429':
          description: 'Too Many Requests: this API key''s job quota is used up (code job_quota)'
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
  /api/v1/robots/{robot_id}/regions/{region_id}/sampling-plan:
    post:
      tags:
      - calibration
      summary: Sampling Plan
      description: 'Sampling positions in the region''s box with the centre orientation: Latin hypercube

        (``strategy: lhs``), or where a trained model knows least (``strategy: uncertainty``).'
      operationId: create_sampling_plan
      security:
      - APIKeyHeader: []
      parameters:
      - name: robot_id
        in: path
        required: true
        schema:
          type: integer
          maximum: 2147483647
          minimum: 1
          title: Robot Id
      - name: region_id
        in: path
        required: true
        schema:
          type: integer
          maximum: 2147483647
          minimum: 1
          title: Region Id
      requestBody:
        required: true
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/SamplingPlanRequest'
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/SamplingPlanOut'
        '401':
          description: Unauthorized
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '403':
          description: Forbidden
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '404':
          description: Not Found
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '409':
          description: Conflict
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '413':
          description: Request Entity Too Large
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '415':
          description: Unsupported Media Type
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '422':
          description: Unprocessable Entity
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '503':
          description: Service Unavailable
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
  /api/v1/campaigns:
    post:
      tags:
      - campaigns
      summary: Create Campaign
      operationId: create_campaign
      security:
      - APIKeyHeader: []
      requestBody:
        required: true
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/CampaignCreate'
      responses:
        '201':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/CampaignOut'
        '401':
          description: Unauthorized
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '403':
          description: Forbidden
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '404':
          description: Not Found
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '409':
          description: Conflict
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '413':
          description: Request Entity Too Large
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '415':
          description: Unsupported Media Type
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '422':
          description: Unprocessable Entity
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '503':
          description: Service Unavailable
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
    get:
      tags:
      - campaigns
      summary: List Campaigns
      operationId: list_campaigns
      security:
      - APIKeyHeader: []
      parameters:
      - name: robot_id
        in: query
        required: false
        schema:
          anyOf:
          - type: integer
            maximum: 2147483647
            minimum: 1
          - type: 'null'
          title: Robot Id
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                type: array
                items:
                  $ref: '#/components/schemas/CampaignOut'
                title: Response List Campaigns
        '401':
          description: Unauthorized
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '403':
          description: Forbidden
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '404':
          description: Not Found
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '409':
          description: Conflict
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '413':
          description: Request Entity Too Large
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '415':
          description: Unsupported Media Type
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '422':
          description: Unprocessable Entity
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '503':
          description: Service Unavailable
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
  /api/v1/campaigns/{campaign_id}:
    get:
      tags:
      - campaigns
      summary: Get Campaign
      operationId: get_campaign
      security:
      - APIKeyHeader: []
      parameters:
      - name: campaign_id
        in: path
        required: true
        schema:
          type: integer
          maximum: 2147483647
          minimum: 1
          title: Campaign Id
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/CampaignOut'
        '401':
          description: Unauthorized
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '403':
          description: Forbidden
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '404':
          description: Not Found
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '409':
          description: Conflict
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '413':
          description: Request Entity Too Large
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '415':
          description: Unsupported Media Type
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '422':
          description: Unprocessable Entity
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '503':
          description: Service Unavailable
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
    delete:
      tags:
      - campaigns
      summary: Archive Campaign
      description: 'Archive: hidden from lists, kept for the models trained on it.'
      operationId: archive_campaign
      security:
      - APIKeyHeader: []
      parameters:
      - name: campaign_id
        in: path
        required: true
        schema:
          type: integer
          maximum: 2147483647
          minimum: 1
          title: Campaign Id
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/CampaignOut'
        '401':
          description: Unauthorized
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '403':
          description: Forbidden
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '404':
          description: Not Found
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '409':
          description: Conflict
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '413':
          description: Request Entity Too Large
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '415':
          description: Unsupported Media Type
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '422':
          description: Unprocessable Entity
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '503':
          description: Service Unavailable
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
  /api/v1/campaigns/{campaign_id}/measurements:
    post:
      tags:
      - campaigns
      summary: Upload Measurements
      description: 'Upload points as JSON or ``text/csv`` (header ``j1..j6,x,y,z[,label]``). All or nothing.

        JSON points may carry a measured orientation (stored with its orientation error), std,

        temperature and timestamp; tracker files go through ``POST .../imports``.'
      operationId: upload_measurements
      security:
      - APIKeyHeader: []
      parameters:
      - name: campaign_id
        in: path
        required: true
        schema:
          type: integer
          maximum: 2147483647
          minimum: 1
          title: Campaign Id
      - name: frame
        in: query
        required: false
        schema:
          anyOf:
          - enum:
            - world
            - base
            type: string
          - type: 'null'
          description: 'CSV only: frame of x, y, z (JSON gives it in the body)'
          title: Frame
        description: 'CSV only: frame of x, y, z (JSON gives it in the body)'
      - name: angle_unit
        in: query
        required: false
        schema:
          enum:
          - deg
          - rad
          type: string
          description: CSV only
          default: deg
          title: Angle Unit
        description: CSV only
      responses:
        '201':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/UploadResult'
        '401':
          description: Unauthorized
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '403':
          description: Forbidden
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '404':
          description: Not Found
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '409':
          description: Conflict
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '413':
          description: Request Entity Too Large
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '415':
          description: Unsupported Media Type
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '422':
          description: Unprocessable Entity
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '503':
          description: Service Unavailable
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
      requestBody:
        required: true
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/MeasurementUpload'
          text/csv:
            schema:
              type: string
              format: binary
            example: 'j1,j2,j3,j4,j5,j6,x,y,z,label

              0,-90,90,0,45,0,1800.1,5.2,1837.9,p1

              '
    get:
      tags:
      - campaigns
      summary: List Measurements
      operationId: list_measurements
      security:
      - APIKeyHeader: []
      parameters:
      - name: campaign_id
        in: path
        required: true
        schema:
          type: integer
          maximum: 2147483647
          minimum: 1
          title: Campaign Id
      - name: offset
        in: query
        required: false
        schema:
          type: integer
          maximum: 2147483647
          minimum: 0
          default: 0
          title: Offset
      - name: limit
        in: query
        required: false
        schema:
          type: integer
          maximum: 10000
          minimum: 1
          default: 1000
          title: Limit
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/MeasurementPage'
        '401':
          description: Unauthorized
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '403':
          description: Forbidden
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '404':
          description: Not Found
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '409':
          description: Conflict
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '413':
          description: Request Entity Too Large
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '415':
          description: Unsupported Media Type
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '422':
          description: Unprocessable Entity
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '503':
          description: Service Unavailable
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
  /api/v1/campaigns/{campaign_id}/imports:
    post:
      tags:
      - campaigns
      summary: Import File
      description: 'Import a laser-tracker export (IPA, SpatialAnalyzer ASCII, generic CSV). All or nothing;

        a file problem is a 422 naming its line and column. Send ``multipart/form-data`` (``file``,

        ``options`` JSON text, ``format``) or the file as the raw body with ``?format=`` (and

        ``?options=``). Points are world (tracker) points unless ``options.frame`` is ''base''; the

        campaign''s World_T_base (and tool) are estimated from them when it has none, or when

        ``options.register`` asks (see the campaign''s ``registration``).'
      operationId: import_file
      security:
      - APIKeyHeader: []
      parameters:
      - name: campaign_id
        in: path
        required: true
        schema:
          type: integer
          maximum: 2147483647
          minimum: 1
          title: Campaign Id
      - name: format
        in: query
        required: false
        schema:
          anyOf:
          - enum:
            - ipa
            - spatial-analyzer
            - generic-csv
            type: string
          - type: 'null'
          description: 'file format (multipart: may be the `format` field instead)'
          title: Format
        description: 'file format (multipart: may be the `format` field instead)'
      - name: options
        in: query
        required: false
        schema:
          anyOf:
          - type: string
            maxLength: 1000000
          - type: 'null'
          description: 'raw body: JSON object: `frame` (''world'' | ''base'', default ''world''), `register`
            (true | false | {base, tool, loss, f_scale_mm, orientation_weight_mm_per_deg}; default: when
            the campaign has no base frame), and the format''s parser options (spatial-analyzer: `joints`
            required, `joints_unit`, `length_unit`, `name_fields`; generic-csv: `columns`, `units`, `orientation`,
            `delimiter`, `decimal`, `header`, `skip_rows`)'
          title: Options
        description: 'raw body: JSON object: `frame` (''world'' | ''base'', default ''world''), `register`
          (true | false | {base, tool, loss, f_scale_mm, orientation_weight_mm_per_deg}; default: when
          the campaign has no base frame), and the format''s parser options (spatial-analyzer: `joints`
          required, `joints_unit`, `length_unit`, `name_fields`; generic-csv: `columns`, `units`, `orientation`,
          `delimiter`, `decimal`, `header`, `skip_rows`)'
      responses:
        '201':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ImportResult'
        '401':
          description: Unauthorized
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '403':
          description: Forbidden
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '404':
          description: Not Found
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '409':
          description: Conflict
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '413':
          description: file or point count too large
        '415':
          description: Unsupported Media Type
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '422':
          description: Unprocessable Entity
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '503':
          description: Service Unavailable
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
      requestBody:
        required: true
        content:
          multipart/form-data:
            schema:
              type: object
              required:
              - file
              properties:
                file:
                  type: string
                  format: binary
                format:
                  type: string
                  enum:
                  - ipa
                  - spatial-analyzer
                  - generic-csv
                  description: or ?format=
                options:
                  type: string
                  description: 'JSON object: `frame` (''world'' | ''base'', default ''world''), `register`
                    (true | false | {base, tool, loss, f_scale_mm, orientation_weight_mm_per_deg}; default:
                    when the campaign has no base frame), and the format''s parser options (spatial-analyzer:
                    `joints` required, `joints_unit`, `length_unit`, `name_fields`; generic-csv: `columns`,
                    `units`, `orientation`, `delimiter`, `decimal`, `header`, `skip_rows`)'
          text/csv:
            schema:
              type: string
              format: binary
              description: the file itself; ?format=
          text/plain:
            schema:
              type: string
              format: binary
              description: the file itself; ?format=
          application/octet-stream:
            schema:
              type: string
              format: binary
              description: the file itself; ?format=
  /api/v1/models:
    post:
      tags:
      - models
      summary: Create Model
      description: 'Queue a training job; poll ``GET /models/{id}`` for its status. 429 (``job_quota``)

        when this key already has its quota of trainings queued or running.'
      operationId: create_model
      security:
      - APIKeyHeader: []
      requestBody:
        required: true
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/ModelCreate'
      responses:
        '202':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ModelQueued'
        '401':
          description: Unauthorized
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '403':
          description: Forbidden
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '404':
          description: Not Found
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '409':
          description: Conflict
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '413':
          description: Request Entity Too Large
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '415':
          description: Unsupported Media Type
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '422':
          description: Unprocessable Entity
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '503':
          description: Service Unavailable
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '429':
          description: 'Too Many Requests: this API key''s job quota is used up (code job_quota)'
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
    get:
      tags:
      - models
      summary: List Models
      operationId: list_models
      security:
      - APIKeyHeader: []
      parameters:
      - name: robot_id
        in: query
        required: false
        schema:
          anyOf:
          - type: integer
            maximum: 2147483647
            minimum: 1
          - type: 'null'
          title: Robot Id
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                type: array
                items:
                  $ref: '#/components/schemas/ModelOut'
                title: Response List Models
        '401':
          description: Unauthorized
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '403':
          description: Forbidden
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '404':
          description: Not Found
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '409':
          description: Conflict
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '413':
          description: Request Entity Too Large
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '415':
          description: Unsupported Media Type
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '422':
          description: Unprocessable Entity
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '503':
          description: Service Unavailable
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
  /api/v1/models/{model_id}:
    get:
      tags:
      - models
      summary: Get Model
      operationId: get_model
      security:
      - APIKeyHeader: []
      parameters:
      - name: model_id
        in: path
        required: true
        schema:
          type: integer
          maximum: 2147483647
          minimum: 1
          title: Model Id
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ModelOut'
        '401':
          description: Unauthorized
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '403':
          description: Forbidden
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '404':
          description: Not Found
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '409':
          description: Conflict
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '413':
          description: Request Entity Too Large
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '415':
          description: Unsupported Media Type
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '422':
          description: Unprocessable Entity
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '503':
          description: Service Unavailable
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
  /api/v1/models/{model_id}/activate:
    post:
      tags:
      - models
      summary: Activate
      operationId: activate_model
      security:
      - APIKeyHeader: []
      parameters:
      - name: model_id
        in: path
        required: true
        schema:
          type: integer
          maximum: 2147483647
          minimum: 1
          title: Model Id
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ActiveModelOut'
        '401':
          description: Unauthorized
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '403':
          description: Forbidden
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '404':
          description: Not Found
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '409':
          description: Conflict
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '413':
          description: Request Entity Too Large
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '415':
          description: Unsupported Media Type
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '422':
          description: Unprocessable Entity
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '503':
          description: Service Unavailable
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
  /api/v1/robots/{robot_id}/active-model/rollback:
    post:
      tags:
      - models
      summary: Rollback Active Model
      description: 'Make the previously active model active again (recorded in the activation history;

        409 ``no_previous_model`` when nothing was active before).'
      operationId: rollback_active_model
      security:
      - APIKeyHeader: []
      parameters:
      - name: robot_id
        in: path
        required: true
        schema:
          type: integer
          maximum: 2147483647
          minimum: 1
          title: Robot Id
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ActiveModelOut'
        '401':
          description: Unauthorized
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '403':
          description: Forbidden
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '404':
          description: Not Found
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '409':
          description: Conflict
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '413':
          description: Request Entity Too Large
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '415':
          description: Unsupported Media Type
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '422':
          description: Unprocessable Entity
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '503':
          description: Service Unavailable
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
  /api/v1/robots/{robot_id}/activations:
    get:
      tags:
      - models
      summary: List Activations
      description: The robot's active-model changes, newest first (activate and rollback).
      operationId: list_activations
      security:
      - APIKeyHeader: []
      parameters:
      - name: robot_id
        in: path
        required: true
        schema:
          type: integer
          maximum: 2147483647
          minimum: 1
          title: Robot Id
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                type: array
                items:
                  $ref: '#/components/schemas/ActivationOut'
                title: Response List Activations
        '401':
          description: Unauthorized
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '403':
          description: Forbidden
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '404':
          description: Not Found
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '409':
          description: Conflict
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '413':
          description: Request Entity Too Large
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '415':
          description: Unsupported Media Type
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '422':
          description: Unprocessable Entity
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '503':
          description: Service Unavailable
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
  /api/v1/robots/{robot_id}/active-model:
    get:
      tags:
      - models
      summary: Active Model
      operationId: get_active_model
      security:
      - APIKeyHeader: []
      parameters:
      - name: robot_id
        in: path
        required: true
        schema:
          type: integer
          maximum: 2147483647
          minimum: 1
          title: Robot Id
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ActiveModelOut'
        '401':
          description: Unauthorized
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '403':
          description: Forbidden
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '404':
          description: Not Found
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '409':
          description: Conflict
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '413':
          description: Request Entity Too Large
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '415':
          description: Unsupported Media Type
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '422':
          description: Unprocessable Entity
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '503':
          description: Service Unavailable
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
  /api/v1/models/{model_id}/predict:
    post:
      tags:
      - models
      summary: Predict
      description: Predicted positioning error at recorded configurations (held-out evaluation).
      operationId: predict_errors
      security:
      - APIKeyHeader: []
      parameters:
      - name: model_id
        in: path
        required: true
        schema:
          type: integer
          maximum: 2147483647
          minimum: 1
          title: Model Id
      requestBody:
        required: true
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/PredictRequest'
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/PredictOut'
        '401':
          description: Unauthorized
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '403':
          description: Forbidden
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '404':
          description: Not Found
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '409':
          description: Conflict
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '413':
          description: Request Entity Too Large
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '415':
          description: Unsupported Media Type
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '422':
          description: Unprocessable Entity
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '503':
          description: Service Unavailable
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
  /api/v1/campaigns/{campaign_id}/semivariogram:
    get:
      tags:
      - analysis
      summary: Campaign Semivariogram
      description: 'Empirical semivariogram of the campaign''s errors over joint distance (Li et al. 2023,

        eq. 5-6) with the fitted variogram model; ``Accept: image/png`` for the figure. Exact up to

        2 000 000 pairs, a seeded sample of that many above (``sampled``, ``n_pairs``); campaigns

        of more than 200 000 points are refused (422).'
      operationId: get_campaign_semivariogram
      security:
      - APIKeyHeader: []
      parameters:
      - name: campaign_id
        in: path
        required: true
        schema:
          type: integer
          maximum: 2147483647
          minimum: 1
          title: Campaign Id
      - name: axis
        in: query
        required: false
        schema:
          enum:
          - x
          - y
          - z
          - norm
          type: string
          default: norm
          title: Axis
      - name: bins
        in: query
        required: false
        schema:
          type: integer
          maximum: 200
          minimum: 1
          default: 20
          title: Bins
      responses:
        '200':
          description: JSON, or PNG with Accept
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/SemivariogramOut'
            image/png:
              schema:
                type: string
                format: binary
        '401':
          description: Unauthorized
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '403':
          description: Forbidden
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '404':
          description: Not Found
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '409':
          description: Conflict
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '413':
          description: Request Entity Too Large
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '415':
          description: Unsupported Media Type
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '422':
          description: Unprocessable Entity
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '503':
          description: Service Unavailable
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
  /api/v1/analysis/tcp-uncertainty:
    post:
      tags:
      - analysis
      summary: Tcp Uncertainty
      description: 'Queue the TCP-uncertainty similarity study (Li et al. 2023, Sec. 2.1, Figs 3-5) on
        the

        robot''s DH and default tool (analysis queue, n <= 5000, the analysis time limit); poll

        ``GET /analysis/jobs/{id}`` for progress and numbers, ``DELETE`` it to cancel. 429

        (``job_quota``) when this key already has its quota of analysis jobs queued or running.'
      operationId: queue_tcp_uncertainty
      requestBody:
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/TcpUncertaintyRequest'
        required: true
      responses:
        '202':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/AnalysisJobQueued'
        '401':
          description: Unauthorized
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '403':
          description: Forbidden
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '404':
          description: Not Found
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '409':
          description: Conflict
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '413':
          description: Request Entity Too Large
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '415':
          description: Unsupported Media Type
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '422':
          description: Unprocessable Entity
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '503':
          description: Service Unavailable
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '429':
          description: 'Too Many Requests: this API key''s job quota is used up (code job_quota)'
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
      security:
      - APIKeyHeader: []
  /api/v1/analysis/jobs/{job_id}:
    get:
      tags:
      - analysis
      summary: Analysis Job
      description: 'Status, percent done and, when ready, the numbers; ``Accept: image/png`` for the grid

        of |delta e| over joint distance (rows x, y, z; columns the TCP error levels), 409 until

        the job is ready.'
      operationId: get_analysis_job
      security:
      - APIKeyHeader: []
      parameters:
      - name: job_id
        in: path
        required: true
        schema:
          type: integer
          maximum: 2147483647
          minimum: 1
          title: Job Id
      responses:
        '200':
          description: JSON, or PNG with Accept
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/AnalysisJobOut'
            image/png:
              schema:
                type: string
                format: binary
        '401':
          description: Unauthorized
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '403':
          description: Forbidden
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '404':
          description: Not Found
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '409':
          description: Conflict
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '413':
          description: Request Entity Too Large
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '415':
          description: Unsupported Media Type
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '422':
          description: Unprocessable Entity
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '503':
          description: Service Unavailable
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
    delete:
      tags:
      - analysis
      summary: Cancel Analysis Job
      description: 'Cancel a queued or running analysis job: a queued one never starts, a running one
        stops

        at its next progress checkpoint and stores nothing (409 once it is over).'
      operationId: cancel_analysis_job
      security:
      - APIKeyHeader: []
      parameters:
      - name: job_id
        in: path
        required: true
        schema:
          type: integer
          maximum: 2147483647
          minimum: 1
          title: Job Id
      responses:
        '200':
          description: Successful Response
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/AnalysisJobOut'
        '401':
          description: Unauthorized
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '403':
          description: Forbidden
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '404':
          description: Not Found
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '409':
          description: Conflict
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '413':
          description: Request Entity Too Large
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '415':
          description: Unsupported Media Type
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '422':
          description: Unprocessable Entity
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '503':
          description: Service Unavailable
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
  /api/v1/models/{model_id}/report:
    get:
      tags:
      - analysis
      summary: Model Report
      description: 'The model''s accuracy report: uncompensated and cross-validated residual per region

        (Li et al. 2023, Table 4 layout; per campaign for global models), CV histogram, error vectors

        and, when the audit log has answers of the model, its drill run.'
      operationId: get_model_report
      security:
      - APIKeyHeader: []
      parameters:
      - name: model_id
        in: path
        required: true
        schema:
          type: integer
          maximum: 2147483647
          minimum: 1
          title: Model Id
      - name: tolerance_mm
        in: query
        required: false
        schema:
          anyOf:
          - type: number
            maximum: 1000
            exclusiveMinimum: 0
          - type: 'null'
          description: 'acceptance: each region passes when every point''s cross-validated residual |e|
            is within it (mm)'
          title: Tolerance Mm
        description: 'acceptance: each region passes when every point''s cross-validated residual |e|
          is within it (mm)'
      responses:
        '200':
          description: JSON; PNG (summary figure) or a self-contained HTML page with Accept
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/ModelReportOut'
            image/png:
              schema:
                type: string
                format: binary
            text/html:
              schema:
                type: string
        '401':
          description: Unauthorized
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '403':
          description: Forbidden
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '404':
          description: Not Found
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '409':
          description: Conflict
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '413':
          description: Request Entity Too Large
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '415':
          description: Unsupported Media Type
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '422':
          description: Unprocessable Entity
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
        '503':
          description: Service Unavailable
          content:
            application/problem+json:
              schema:
                $ref: '#/components/schemas/Problem'
components:
  schemas:
    ActivationOut:
      properties:
        id:
          type: integer
          title: Id
        robot_id:
          type: integer
          title: Robot Id
        model_id:
          type: integer
          title: Model Id
        previous_model_id:
          anyOf:
          - type: integer
          - type: 'null'
          title: Previous Model Id
        action:
          type: string
          title: Action
          description: activate | rollback
        by:
          anyOf:
          - type: string
          - type: 'null'
          title: By
        at:
          type: string
          format: date-time
          title: At
      type: object
      required:
      - id
      - robot_id
      - model_id
      - previous_model_id
      - action
      - by
      - at
      title: ActivationOut
      description: One change of a robot's active model.
    ActiveModelOut:
      properties:
        robot_id:
          type: integer
          title: Robot Id
        model_id:
          type: integer
          title: Model Id
        activated_by:
          anyOf:
          - type: string
          - type: 'null'
          title: Activated By
        activated_at:
          type: string
          format: date-time
          title: Activated At
        previous_model_id:
          anyOf:
          - type: integer
          - type: 'null'
          title: Previous Model Id
          description: what POST /robots/{id}/active-model/rollback would make active
        model:
          $ref: '#/components/schemas/ModelOut'
      type: object
      required:
      - robot_id
      - model_id
      - activated_by
      - activated_at
      - model
      title: ActiveModelOut
    AnalysisJobOut:
      properties:
        id:
          type: integer
          title: Id
        kind:
          type: string
          title: Kind
          description: tcp-uncertainty | calibration-plan
        robot_id:
          anyOf:
          - type: integer
          - type: 'null'
          title: Robot Id
        params:
          additionalProperties: true
          type: object
          title: Params
          description: the request, with defaults filled in
        joint_errors:
          anyOf:
          - type: string
          - type: 'null'
          title: Joint Errors
          description: the joint-error mode used (per_set | shared)
        status:
          type: string
          title: Status
          description: queued | running | ready | failed | cancelled
        progress_pct:
          type: number
          title: Progress Pct
          description: percent done (0-100)
        error:
          anyOf:
          - type: string
          - type: 'null'
          title: Error
        result:
          anyOf:
          - additionalProperties: true
            type: object
          - type: 'null'
          title: Result
          description: 'the study''s numbers (semivariance ratios per axis and level, closed-form predictions,
            bins); GET with Accept: image/png for the Figs 3-5 grid'
        has_png:
          type: boolean
          title: Has Png
        created_by:
          anyOf:
          - type: string
          - type: 'null'
          title: Created By
        created_at:
          type: string
          format: date-time
          title: Created At
        finished_at:
          anyOf:
          - type: string
            format: date-time
          - type: 'null'
          title: Finished At
      type: object
      required:
      - id
      - kind
      - robot_id
      - params
      - joint_errors
      - status
      - progress_pct
      - error
      - has_png
      - created_by
      - created_at
      - finished_at
      title: AnalysisJobOut
    AnalysisJobQueued:
      properties:
        id:
          type: integer
          title: Id
        kind:
          type: string
          title: Kind
        status:
          type: string
          title: Status
        joint_errors:
          type: string
          enum:
          - per_set
          - shared
          title: Joint Errors
          description: the joint-error mode the study uses
      type: object
      required:
      - id
      - kind
      - status
      - joint_errors
      title: AnalysisJobQueued
    AngleConventionIn:
      properties:
        mode:
          type: string
          enum:
          - ORIRPY
          - ORIEULER
          - ORIRPY2
          title: Mode
          description: orientation G code the angle words follow (a G code in the program itself wins)
          default: ORIRPY
        axis_words:
          type: string
          enum:
          - A2B2C2
          - ABC
          - RXRYRZ
          title: Axis Words
          description: NC words of the three angles
          default: A2B2C2
        tool_axis_change:
          anyOf:
          - type: string
            enum:
            - kuka_x_to_nc_z
            - identity
          - items:
              items:
                type: number
              type: array
              maxItems: 3
              minItems: 3
            type: array
            maxItems: 3
            minItems: 3
          title: Tool Axis Change
          description: 'kuka_R_nc, KUKA tool frame <- NC tool frame: Ry(+90 deg) by default, or a 3x3
            rotation matrix'
          default: kuka_x_to_nc_z
        md21100:
          anyOf:
          - type: integer
            enum:
            - 0
            - 1
          - type: 'null'
          title: Md21100
          description: MD21100 $MC_ORIENTATION_IS_EULER of the NC (0 RPY, 1 Euler), null = not stated;
            when given it must agree with mode (1 with ORIEULER, 0 with ORIRPY/ORIRPY2)
        md21102:
          type: integer
          enum:
          - 0
          - 1
          title: Md21102
          description: 'MD21102 $MC_ORI_DEF_WITH_G_CODE of the NC; only 0 is implemented (the ORIRPY definition
            the Siemens manual states for 0): 1 is refused'
          default: 0
        md10600:
          type: integer
          enum:
          - 1
          - 2
          title: Md10600
          description: 'MD10600 $MN_FRAME_ANGLE_INPUT_MODE (1 RPY, 2 Euler) for the reported active frame;
            only 1 is implemented: 2 is refused'
          default: 1
        working_plane:
          type: string
          enum:
          - G17
          - G18
          - G19
          title: Working Plane
          description: the programs' working plane; only G17 is implemented
          default: G17
      additionalProperties: false
      type: object
      title: AngleConventionIn
      description: '``app.pcs.angles.AngleConvention.from_settings`` arguments.'
    AppliedOut:
      properties:
        robot_id:
          type: integer
          title: Robot Id
          description: the new robot version
      type: object
      required:
      - robot_id
      title: AppliedOut
    AuditOut:
      properties:
        id:
          type: integer
          title: Id
        robot_id:
          anyOf:
          - type: integer
          - type: 'null'
          title: Robot Id
        model_id:
          anyOf:
          - type: integer
          - type: 'null'
          title: Model Id
        at:
          type: string
          format: date-time
          title: At
        api_key_name:
          anyOf:
          - type: string
          - type: 'null'
          title: Api Key Name
        route:
          type: string
          title: Route
        outcome:
          type: string
          title: Outcome
        code:
          anyOf:
          - type: string
          - type: 'null'
          title: Code
        request:
          additionalProperties: true
          type: object
          title: Request
        response:
          additionalProperties: true
          type: object
          title: Response
      type: object
      required:
      - id
      - robot_id
      - model_id
      - at
      - api_key_name
      - route
      - outcome
      - code
      - request
      - response
      title: AuditOut
    AuditPage:
      properties:
        total:
          type: integer
          title: Total
        offset:
          type: integer
          title: Offset
        limit:
          type: integer
          title: Limit
        entries:
          items:
            $ref: '#/components/schemas/AuditOut'
          type: array
          title: Entries
      type: object
      required:
      - total
      - offset
      - limit
      - entries
      title: AuditPage
    AuditPruneOut:
      properties:
        deleted:
          type: integer
          title: Deleted
        before:
          type: string
          format: date-time
          title: Before
        audit_id:
          type: integer
          title: Audit Id
      type: object
      required:
      - deleted
      - before
      - audit_id
      title: AuditPruneOut
    AxisCircles:
      properties:
        points_axis1_world:
          items:
            items:
              type: number
              maximum: 1000000.0
              minimum: -1000000.0
            type: array
            maxItems: 3
            minItems: 3
            description: mm, each within +-1 km
          type: array
          maxItems: 100000
          minItems: 2
          title: Points Axis1 World
        axis1_deg:
          items:
            type: number
          type: array
          maxItems: 100000
          minItems: 3
          title: Axis1 Deg
        points_axis2_world:
          items:
            items:
              type: number
              maximum: 1000000.0
              minimum: -1000000.0
            type: array
            maxItems: 3
            minItems: 3
            description: mm, each within +-1 km
          type: array
          maxItems: 100000
          minItems: 2
          title: Points Axis2 World
        axis2_deg:
          items:
            type: number
          type: array
          maxItems: 100000
          minItems: 3
          title: Axis2 Deg
        joints_axis2:
          items:
            type: number
          type: array
          maxItems: 6
          minItems: 6
          title: Joints Axis2
          description: six axis values in degrees (A1..A6)
      additionalProperties: false
      type: object
      required:
      - points_axis1_world
      - axis1_deg
      - points_axis2_world
      - axis2_deg
      - joints_axis2
      title: AxisCircles
      description: 'Classic: TCP circles while only A1 moves, then only A2 (other axes at joints_axis2).'
    BaseFrameCreate:
      properties:
        world_T_base:
          anyOf:
          - $ref: '#/components/schemas/PoseIn'
          - type: 'null'
        targets_platform:
          anyOf:
          - items:
              items:
                type: number
                maximum: 1000000.0
                minimum: -1000000.0
              type: array
              maxItems: 3
              minItems: 3
              description: mm, each within +-1 km
            type: array
            minItems: 3
          - type: 'null'
          title: Targets Platform
        targets_world:
          anyOf:
          - items:
              items:
                type: number
                maximum: 1000000.0
                minimum: -1000000.0
              type: array
              maxItems: 3
              minItems: 3
              description: mm, each within +-1 km
            type: array
            minItems: 3
          - type: 'null'
          title: Targets World
        platform_T_base:
          anyOf:
          - $ref: '#/components/schemas/PoseIn'
          - type: 'null'
        l_path:
          anyOf:
          - $ref: '#/components/schemas/LPath'
          - type: 'null'
        axis_circles:
          anyOf:
          - $ref: '#/components/schemas/AxisCircles'
          - type: 'null'
      additionalProperties: false
      type: object
      title: BaseFrameCreate
      description: 'One of: a known ``world_T_base``; reference targets (platform frame {P}); the ELM

        paper''s L-shaped path; circles of single-axis motions.'
    BaseFrameOut:
      properties:
        id:
          type: integer
          title: Id
        robot_id:
          type: integer
          title: Robot Id
        world_T_base:
          $ref: '#/components/schemas/Pose'
        method:
          type: string
          title: Method
        is_current:
          type: boolean
          title: Is Current
        diagnostics:
          additionalProperties: true
          type: object
          title: Diagnostics
        created_by:
          anyOf:
          - type: string
          - type: 'null'
          title: Created By
        created_at:
          type: string
          format: date-time
          title: Created At
      type: object
      required:
      - id
      - robot_id
      - world_T_base
      - method
      - is_current
      - diagnostics
      - created_by
      - created_at
      title: BaseFrameOut
    BatchError:
      properties:
        status:
          type: integer
          title: Status
        code:
          anyOf:
          - type: string
          - type: 'null'
          title: Code
        detail:
          type: string
          title: Detail
      type: object
      required:
      - status
      - code
      - detail
      title: BatchError
    BatchItem:
      properties:
        index:
          type: integer
          title: Index
        result:
          anyOf:
          - $ref: '#/components/schemas/CompensateOut'
          - type: 'null'
        error:
          anyOf:
          - $ref: '#/components/schemas/BatchError'
          - type: 'null'
      type: object
      required:
      - index
      title: BatchItem
    BatchOut:
      properties:
        results:
          items:
            $ref: '#/components/schemas/BatchItem'
          type: array
          title: Results
      type: object
      required:
      - results
      title: BatchOut
    BatchPose:
      properties:
        joints_hint:
          anyOf:
          - items:
              type: number
            type: array
            maxItems: 6
            minItems: 6
            description: six axis values in degrees (A1..A6)
          - type: 'null'
          title: Joints Hint
          description: 'axis values (deg): the configuration nearest them answers'
        status:
          anyOf:
          - type: integer
            maximum: 7.0
            minimum: 0.0
          - type: 'null'
          title: Status
          description: KUKA S / 840D STAT bits
        turn:
          anyOf:
          - type: integer
            maximum: 63.0
            minimum: 0.0
          - type: 'null'
          title: Turn
          description: KUKA T / 840D TU bits
        pose:
          anyOf:
          - $ref: '#/components/schemas/PoseIn'
          - type: 'null'
          description: desired frame of the default tool, robot base frame
        x:
          anyOf:
          - type: number
            maximum: 1000000.0
            minimum: -1000000.0
          - type: 'null'
          title: X
          description: mm (the item is itself the pose)
        y:
          anyOf:
          - type: number
            maximum: 1000000.0
            minimum: -1000000.0
          - type: 'null'
          title: Y
        z:
          anyOf:
          - type: number
            maximum: 1000000.0
            minimum: -1000000.0
          - type: 'null'
          title: Z
        a:
          anyOf:
          - type: number
          - type: 'null'
          title: A
          description: deg, KUKA A (default 0)
        b:
          anyOf:
          - type: number
          - type: 'null'
          title: B
        c:
          anyOf:
          - type: number
          - type: 'null'
          title: C
      additionalProperties: false
      type: object
      title: BatchPose
      description: 'One batch item: a pose ``{x, y, z, a?, b?, c?}``, or ``{pose, ...}``, with its own

        configuration (``joints_hint``, ``status``, ``turn``) in either form.'
    BatchRequest:
      properties:
        poses:
          items:
            $ref: '#/components/schemas/BatchPose'
          type: array
          maxItems: 100000
          minItems: 1
          title: Poses
          description: a pose, or {pose, joints_hint?, status?, turn?} with its configuration
        model_id:
          anyOf:
          - type: integer
            maximum: 2147483647.0
            minimum: 1.0
          - type: 'null'
          title: Model Id
        uncertainty:
          type: boolean
          title: Uncertainty
          description: 'add predicted_error_std and bound_95_mm to the answer (always added when a tolerance
            applies); default false: the uncertainty is not computed'
          default: false
        tolerance_mm:
          anyOf:
          - type: number
            maximum: 1000.0
            exclusiveMinimum: 0.0
          - type: 'null'
          title: Tolerance Mm
          description: 'largest accepted bound_95_mm (mm) of an answer: tightens the robot''s/region''s
            compensation setting, never widens it; above it the answer is refused (uncertain) (one for
            every item)'
      additionalProperties: false
      type: object
      required:
      - poses
      title: BatchRequest
    Bounds:
      properties:
        min:
          items:
            type: number
            maximum: 1000000.0
            minimum: -1000000.0
          type: array
          maxItems: 3
          minItems: 3
          title: Min
          description: mm, each within +-1 km
        max:
          items:
            type: number
            maximum: 1000000.0
            minimum: -1000000.0
          type: array
          maxItems: 3
          minItems: 3
          title: Max
          description: mm, each within +-1 km
      additionalProperties: false
      type: object
      required:
      - min
      - max
      title: Bounds
    CampaignCreate:
      properties:
        robot_id:
          type: integer
          maximum: 2147483647.0
          minimum: 1.0
          title: Robot Id
        name:
          type: string
          maxLength: 200
          minLength: 1
          title: Name
        tool:
          anyOf:
          - type: string
            const: default
          - $ref: '#/components/schemas/RegionRef'
          - $ref: '#/components/schemas/PoseIn'
          title: Tool
          description: 'tool active on the controller while measuring: ''default'', {''region_id''} (that
            region''s current tool) or a W_T_T pose; a copy is stored'
          default: default
        region_id:
          anyOf:
          - type: integer
            maximum: 2147483647.0
            minimum: 1.0
          - type: 'null'
          title: Region Id
          description: region the points sample
        world_T_base:
          anyOf:
          - $ref: '#/components/schemas/PoseIn'
          - type: 'null'
          description: defaults to a copy of the robot's current base frame
        notes:
          anyOf:
          - type: string
            maxLength: 10000
          - type: 'null'
          title: Notes
      additionalProperties: false
      type: object
      required:
      - robot_id
      - name
      title: CampaignCreate
    CampaignOut:
      properties:
        id:
          type: integer
          title: Id
        robot_id:
          type: integer
          title: Robot Id
        name:
          type: string
          title: Name
        tool:
          $ref: '#/components/schemas/Pose'
        tool_source:
          type: string
          title: Tool Source
        tool_region_id:
          anyOf:
          - type: integer
          - type: 'null'
          title: Tool Region Id
        region_id:
          anyOf:
          - type: integer
          - type: 'null'
          title: Region Id
        world_T_base:
          anyOf:
          - $ref: '#/components/schemas/Pose'
          - type: 'null'
        notes:
          anyOf:
          - type: string
          - type: 'null'
          title: Notes
        point_count:
          type: integer
          title: Point Count
        archived:
          type: boolean
          title: Archived
        created_by:
          anyOf:
          - type: string
          - type: 'null'
          title: Created By
        created_at:
          type: string
          format: date-time
          title: Created At
        errors:
          anyOf:
          - $ref: '#/components/schemas/ErrorStats'
          - type: 'null'
          description: '|measured - nominal| statistics'
        registration:
          anyOf:
          - $ref: '#/components/schemas/CampaignRegistration'
          - type: 'null'
          description: per-campaign base frame / tool estimation, when one was run
      type: object
      required:
      - id
      - robot_id
      - name
      - tool
      - tool_source
      - tool_region_id
      - region_id
      - world_T_base
      - notes
      - point_count
      - archived
      - created_by
      - created_at
      title: CampaignOut
    CampaignRegistration:
      properties:
        method:
          type: string
          title: Method
          description: '''register_campaign'' (least squares on the imported points)'
        format:
          anyOf:
          - type: string
          - type: 'null'
          title: Format
          description: import format the points came from
        world_T_base:
          $ref: '#/components/schemas/Pose'
          description: estimated World_T_base (now the campaign's copy)
        tool:
          $ref: '#/components/schemas/Pose'
          description: W_T_T after the fit (the campaign's tool copy)
        initial_world_T_base:
          anyOf:
          - $ref: '#/components/schemas/Pose'
          - type: 'null'
          description: 'starting value (None: Kabsch fit of nominal onto measured points)'
        initial_tool:
          $ref: '#/components/schemas/Pose'
        estimated:
          items:
            type: string
          type: array
          title: Estimated
          description: 'estimated parameters: base_rx..base_z, tool_x..tool_z, tool_rx..tool_rz'
        std:
          additionalProperties:
            type: number
          type: object
          title: Std
          description: 1-sigma per estimated parameter (mm or deg)
        residual_before_mm:
          $ref: '#/components/schemas/Stats'
          description: '|predicted - measured| at the start'
        residual_mm:
          $ref: '#/components/schemas/Stats'
          description: '|predicted - measured| after the fit'
        orientation_residual_deg:
          anyOf:
          - $ref: '#/components/schemas/Stats'
          - type: 'null'
        orientation_weight_mm_per_deg:
          anyOf:
          - type: number
          - type: 'null'
          title: Orientation Weight Mm Per Deg
        condition_number:
          type: number
          title: Condition Number
        n_points:
          type: integer
          title: N Points
        iterations:
          type: integer
          title: Iterations
        seconds:
          type: number
          title: Seconds
        loss:
          type: string
          title: Loss
          default: linear
        warnings:
          items:
            type: string
          type: array
          title: Warnings
      type: object
      required:
      - method
      - world_T_base
      - tool
      - initial_tool
      - estimated
      - std
      - residual_before_mm
      - residual_mm
      - condition_number
      - n_points
      - iterations
      - seconds
      title: CampaignRegistration
      description: 'World_T_base (and the tool) estimated from the campaign''s own tracker points

        (app.calibration.registration.register_campaign), with the fit''s diagnostics.'
    CompensateOut:
      properties:
        pose:
          $ref: '#/components/schemas/Pose'
          description: compensated frame to command with the default tool
        correction:
          items:
            type: number
          type: array
          title: Correction
          description: c - p, mm, base frame
        predicted_error:
          items:
            type: number
          type: array
          title: Predicted Error
          description: e(q(c)), mm, base frame
        predicted_error_std:
          anyOf:
          - items:
              type: number
            type: array
          - type: 'null'
          title: Predicted Error Std
          description: standard deviation (mm, per base-frame axis x, y, z) of the position error left
            after compensating (model uncertainty and repeatability, calibrated at training); present
            when asked (uncertainty) or when a tolerance applies
        bound_95_mm:
          anyOf:
          - type: number
          - type: 'null'
          title: Bound 95 Mm
          description: radius (mm) r with P(|remaining 3-D position error| <= r) = 0.95 from the full
            covariance (about 2.80 sigma for isotropic errors, not 1.96 sigma); present with predicted_error_std
        tool_change:
          anyOf:
          - $ref: '#/components/schemas/Pose'
          - type: 'null'
          description: 'Step 5: Tm^-1 . T0, when Tm != T0'
        orientation_correction:
          anyOf:
          - items:
              type: number
            type: array
          - type: 'null'
          title: Orientation Correction
          description: '6-DoF models: rotvec(R_C . R_P^T) of the commanded frame against the desired one,
            deg, base frame (null for a position-only model)'
        predicted_orientation_error:
          anyOf:
          - items:
              type: number
            type: array
          - type: 'null'
          title: Predicted Orientation Error
          description: '6-DoF models: omega(q(C)), rotvec(R_measured . R_nominal^T) predicted at the answer,
            deg, base frame'
        region:
          anyOf:
          - type: string
          - type: 'null'
          title: Region
        model_id:
          type: integer
          title: Model Id
        joints:
          items:
            type: number
          type: array
          title: Joints
          description: 'axis values (deg) of the configuration the answer was solved in: command exactly
            this branch'
        status:
          type: integer
          title: Status
          description: KUKA S / 840D STAT bits of ``joints``
        turn:
          type: integer
          title: Turn
          description: KUKA T / 840D TU bits of ``joints``
        iterations:
          type: integer
          title: Iterations
        fixed_point_residual_mm:
          anyOf:
          - type: number
          - type: 'null'
          title: Fixed Point Residual Mm
          description: '|c + e(q(c)) - p| (mm) when the fixed point did not converge to its tolerance
            and its best iterate (residual <= 0.01 mm) was answered; absent otherwise'
        warnings:
          items:
            type: string
          type: array
          title: Warnings
          description: e.g. the active model is stale (its reasons)
      type: object
      required:
      - pose
      - correction
      - predicted_error
      - model_id
      - joints
      - status
      - turn
      - iterations
      title: CompensateOut
    CompensateRequest:
      properties:
        joints_hint:
          anyOf:
          - items:
              type: number
            type: array
            maxItems: 6
            minItems: 6
            description: six axis values in degrees (A1..A6)
          - type: 'null'
          title: Joints Hint
          description: 'axis values (deg): the configuration nearest them answers'
        status:
          anyOf:
          - type: integer
            maximum: 7.0
            minimum: 0.0
          - type: 'null'
          title: Status
          description: KUKA S / 840D STAT bits
        turn:
          anyOf:
          - type: integer
            maximum: 63.0
            minimum: 0.0
          - type: 'null'
          title: Turn
          description: KUKA T / 840D TU bits
        pose:
          $ref: '#/components/schemas/PoseIn'
          description: desired frame of the default tool, robot base frame
        model_id:
          anyOf:
          - type: integer
            maximum: 2147483647.0
            minimum: 1.0
          - type: 'null'
          title: Model Id
          description: 'default: the robot''s active model'
        uncertainty:
          type: boolean
          title: Uncertainty
          description: 'add predicted_error_std and bound_95_mm to the answer (always added when a tolerance
            applies); default false: the uncertainty is not computed'
          default: false
        tolerance_mm:
          anyOf:
          - type: number
            maximum: 1000.0
            exclusiveMinimum: 0.0
          - type: 'null'
          title: Tolerance Mm
          description: 'largest accepted bound_95_mm (mm) of an answer: tightens the robot''s/region''s
            compensation setting, never widens it; above it the answer is refused (uncertain)'
      additionalProperties: false
      type: object
      required:
      - pose
      title: CompensateRequest
    CompensationSettingsIn:
      properties:
        tolerance_mm:
          anyOf:
          - type: number
          - type: 'null'
          title: Tolerance Mm
          description: 'largest accepted bound_95_mm (mm) of an answer; null (default): off'
        regions:
          additionalProperties:
            anyOf:
            - type: number
            - type: 'null'
          type: object
          title: Regions
          description: region name -> its own tolerance_mm (mm)
      additionalProperties: false
      type: object
      title: CompensationSettingsIn
    CompensationSettingsOut:
      properties:
        robot_id:
          type: integer
          title: Robot Id
        tolerance_mm:
          anyOf:
          - type: number
          - type: 'null'
          title: Tolerance Mm
          description: 'mm; null: no tolerance (the default)'
        regions:
          additionalProperties:
            type: number
          type: object
          title: Regions
          description: region name -> tolerance_mm (mm)
        configured:
          type: boolean
          title: Configured
          description: 'false: nothing stored, the defaults apply'
      type: object
      required:
      - robot_id
      - tolerance_mm
      - regions
      - configured
      title: CompensationSettingsOut
    DHRow:
      properties:
        a:
          type: number
          maximum: 1000000.0
          minimum: -1000000.0
          title: A
          description: link length, mm
        d:
          type: number
          maximum: 1000000.0
          minimum: -1000000.0
          title: D
          description: link offset, mm
        alpha:
          type: number
          title: Alpha
          description: link twist, deg
        theta_offset:
          type: number
          title: Theta Offset
          description: DH angle at axis value 0, deg
          default: 0.0
        direction:
          type: integer
          enum:
          - 1
          - -1
          title: Direction
          default: 1
        beta:
          type: number
          title: Beta
          description: Hayati rotation about y, deg
          default: 0.0
      additionalProperties: false
      type: object
      required:
      - a
      - d
      - alpha
      title: DHRow
      description: 'Standard DH row: T = Rz(direction*axis + theta_offset) Tz(d) Tx(a) Rx(alpha) Ry(beta).'
    ErrorStats:
      properties:
        count:
          type: integer
          title: Count
        mean_mm:
          anyOf:
          - type: number
          - type: 'null'
          title: Mean Mm
        max_mm:
          anyOf:
          - type: number
          - type: 'null'
          title: Max Mm
        rms_mm:
          anyOf:
          - type: number
          - type: 'null'
          title: Rms Mm
        orientation_count:
          type: integer
          title: Orientation Count
          description: points with a measured orientation
          default: 0
        orientation_mean_deg:
          anyOf:
          - type: number
          - type: 'null'
          title: Orientation Mean Deg
          description: mean |rotvec(R_measured . R_nominal^T)|, deg (6-DoF points only)
        orientation_max_deg:
          anyOf:
          - type: number
          - type: 'null'
          title: Orientation Max Deg
        orientation_rms_deg:
          anyOf:
          - type: number
          - type: 'null'
          title: Orientation Rms Deg
        perpendicularity_mean_deg:
          anyOf:
          - type: number
          - type: 'null'
          title: Perpendicularity Mean Deg
          description: mean angle between the measured and the nominal tool working axis, deg (6-DoF points
            only; the axis of the robot's 840D angle convention)
        perpendicularity_max_deg:
          anyOf:
          - type: number
          - type: 'null'
          title: Perpendicularity Max Deg
        implausible_count:
          type: integer
          title: Implausible Count
          description: points whose |error| exceeds implausible_limit_mm (wrong tool or frame?)
          default: 0
        implausible_limit_mm:
          anyOf:
          - type: number
          - type: 'null'
          title: Implausible Limit Mm
          description: the plausibility limit of |measured - nominal| (50 mm), mm
        implausible_first_seq:
          anyOf:
          - type: integer
          - type: 'null'
          title: Implausible First Seq
          description: seq of the first implausible point, null when none
        warnings:
          items:
            type: string
          type: array
          title: Warnings
          description: for the console
      type: object
      required:
      - count
      - mean_mm
      - max_mm
      - rms_mm
      title: ErrorStats
    ExchangeOut:
      properties:
        r:
          additionalProperties:
            type: number
          type: object
          title: R
          description: exactly the R values to write back, in write order (R[B+0] last)
        handshake:
          type: number
          title: Handshake
          description: 'R[B+0]: 3 result ready, < 0 error code'
        outcome:
          type: string
          enum:
          - ok
          - refused
          - protocol_error
          - error
          title: Outcome
        code:
          anyOf:
          - type: string
          - type: 'null'
          title: Code
          description: refusal / protocol code (outside_region, ...)
        detail:
          type: string
          title: Detail
        seq:
          type: integer
          title: Seq
          description: the echoed sequence counter (-1 if the block had none)
        epoch:
          type: integer
          title: Epoch
          description: the echoed epoch (-1 if the block had none)
          default: -1
        point_id:
          anyOf:
          - type: integer
          - type: 'null'
          title: Point Id
        region:
          anyOf:
          - type: string
          - type: 'null'
          title: Region
        model_id:
          anyOf:
          - type: integer
          - type: 'null'
          title: Model Id
      type: object
      required:
      - r
      - handshake
      - outcome
      - code
      - detail
      - seq
      - point_id
      title: ExchangeOut
    ExchangeRequest:
      properties:
        r:
          anyOf:
          - additionalProperties: true
            type: object
          - items: {}
            type: array
          title: R
          description: 'R number -> value, or values from R[B] on (B+0..B+35: the request part)'
          examples:
          - '100': 1.0
            '101': 17.0
            '102': 4.0
            '103': 176.3
            '104': -1175.854
            '105': 230.911
            '106': -78.906
            '107': 0.0
            '108': 179.75
            '116': 2.0
            '117': 3.0
            '118': -1.0
            '119': -1.0
            '120': 0.0
            '121': 0.0
            '122': 0.0
            '123': 0.0
            '124': 0.0
            '125': 0.0
            '126': 0.0
            '127': -1.0
            '128': 0.0
            '129': 0.0
            '130': 0.0
            '131': 0.0
            '132': 0.0
            '133': 0.0
            '134': 0.0
            '135': 0.0
      type: object
      required:
      - r
      title: ExchangeRequest
      description: 'The block as the HMI read it (layout version 2): ``{"100": 1.0, ...}`` (keys also

        ``R100`` / ``R[100]``) or a list starting at R[B]. Values are not checked here: whatever

        the block holds, the answer is R values with an error code the NC can branch on.'
    FKOut:
      properties:
        poses:
          items:
            $ref: '#/components/schemas/Pose'
          type: array
          title: Poses
      type: object
      required:
      - poses
      title: FKOut
    FKRequest:
      properties:
        joints:
          items:
            items:
              type: number
            type: array
            maxItems: 6
            minItems: 6
            description: six axis values in degrees (A1..A6)
          type: array
          maxItems: 100000
          minItems: 1
          title: Joints
        tool:
          anyOf:
          - $ref: '#/components/schemas/PoseIn'
          - type: 'null'
          description: W_T_T; the robot's default tool if omitted
      additionalProperties: false
      type: object
      required:
      - joints
      title: FKRequest
    Health:
      properties:
        status:
          type: string
          title: Status
        version:
          type: string
          title: Version
        database:
          type: string
          title: Database
        detail:
          anyOf:
          - type: string
          - type: 'null'
          title: Detail
        stale_active_models:
          items:
            $ref: '#/components/schemas/StaleActive'
          type: array
          title: Stale Active Models
          description: 'active models this process found stale when it last prepared them (they still
            answer, with a warning; /compensate with an explicit model_id refuses them): re-train or activate
            another model'
      type: object
      required:
      - status
      - version
      - database
      title: Health
    IKOut:
      properties:
        joints:
          items:
            items:
              type: number
            type: array
          type: array
          title: Joints
      type: object
      required:
      - joints
      title: IKOut
    IKRequest:
      properties:
        poses:
          items:
            $ref: '#/components/schemas/PoseIn'
          type: array
          maxItems: 100000
          minItems: 1
          title: Poses
        seed_joints:
          anyOf:
          - items:
              type: number
            type: array
            maxItems: 6
            minItems: 6
            description: six axis values in degrees (A1..A6)
          - type: 'null'
          title: Seed Joints
          description: choose the nearest configuration
        tool:
          anyOf:
          - $ref: '#/components/schemas/PoseIn'
          - type: 'null'
      additionalProperties: false
      type: object
      required:
      - poses
      title: IKRequest
    ImportColumns:
      properties:
        orientation:
          type: boolean
          title: Orientation
          description: measured orientations (6-DoF) stored
        std:
          type: boolean
          title: Std
          description: per-point position std stored
        temperature:
          type: boolean
          title: Temperature
        timestamp:
          type: boolean
          title: Timestamp
        label:
          type: boolean
          title: Label
      type: object
      required:
      - orientation
      - std
      - temperature
      - timestamp
      - label
      title: ImportColumns
    ImportResult:
      properties:
        count:
          type: integer
          title: Count
          description: points imported
        total:
          type: integer
          title: Total
          description: points in the campaign after this import
        format:
          type: string
          enum:
          - ipa
          - spatial-analyzer
          - generic-csv
          title: Format
        frame:
          type: string
          enum:
          - world
          - base
          title: Frame
        columns:
          $ref: '#/components/schemas/ImportColumns'
        notes:
          items:
            type: string
          type: array
          title: Notes
          description: unit and convention conversions applied
        registration:
          anyOf:
          - $ref: '#/components/schemas/CampaignRegistration'
          - type: 'null'
          description: when this import estimated the campaign's base frame / tool
        timings:
          $ref: '#/components/schemas/ImportTimings'
      type: object
      required:
      - count
      - total
      - format
      - frame
      - columns
      - notes
      - timings
      title: ImportResult
    ImportTimings:
      properties:
        parse_s:
          type: number
          title: Parse S
        register_s:
          anyOf:
          - type: number
          - type: 'null'
          title: Register S
        store_s:
          type: number
          title: Store S
      type: object
      required:
      - parse_s
      - register_s
      - store_s
      title: ImportTimings
    JointsRequest:
      properties:
        joints:
          items:
            items:
              type: number
            type: array
            maxItems: 6
            minItems: 6
            description: six axis values in degrees (A1..A6)
          type: array
          maxItems: 100000
          minItems: 1
          title: Joints
      additionalProperties: false
      type: object
      required:
      - joints
      title: JointsRequest
    KeyCreate:
      properties:
        name:
          type: string
          maxLength: 100
          minLength: 1
          title: Name
        role:
          type: string
          enum:
          - admin
          - engineer
          - hmi
          title: Role
      additionalProperties: false
      type: object
      required:
      - name
      - role
      title: KeyCreate
    KeyCreated:
      properties:
        id:
          type: integer
          title: Id
        name:
          type: string
          title: Name
        role:
          type: string
          title: Role
        key:
          type: string
          title: Key
          description: the secret; shown once, stored only as SHA-256
      type: object
      required:
      - id
      - name
      - role
      - key
      title: KeyCreated
    KeyOut:
      properties:
        id:
          type: integer
          title: Id
        name:
          type: string
          title: Name
        role:
          type: string
          title: Role
        created_at:
          type: string
          format: date-time
          title: Created At
        revoked_at:
          anyOf:
          - type: string
            format: date-time
          - type: 'null'
          title: Revoked At
      type: object
      required:
      - id
      - name
      - role
      - created_at
      - revoked_at
      title: KeyOut
    KinCalCreate:
      properties:
        campaign_ids:
          items:
            type: integer
            maximum: 2147483647.0
            minimum: 1.0
          type: array
          minItems: 1
          title: Campaign Ids
        parameters:
          anyOf:
          - type: string
            const: auto
          - items:
              type: string
            type: array
            minItems: 1
          title: Parameters
          default: auto
        include_base:
          type: boolean
          title: Include Base
          default: true
        include_tool:
          type: boolean
          title: Include Tool
          default: true
        loss:
          type: string
          enum:
          - linear
          - soft_l1
          - huber
          title: Loss
          default: linear
      additionalProperties: false
      type: object
      required:
      - campaign_ids
      title: KinCalCreate
    KinCalOut:
      properties:
        id:
          type: integer
          title: Id
        robot_id:
          type: integer
          title: Robot Id
        campaign_ids:
          items:
            type: integer
          type: array
          title: Campaign Ids
        options:
          additionalProperties: true
          type: object
          title: Options
        status:
          type: string
          title: Status
          description: queued | running | ready | failed
        error:
          anyOf:
          - type: string
          - type: 'null'
          title: Error
        result:
          anyOf:
          - additionalProperties: true
            type: object
          - type: 'null'
          title: Result
          description: identified parameters with std, dropped parameters, condition number, residual
            mean/max/rms before and after (mm)
        identified_dh:
          anyOf:
          - items:
              additionalProperties: true
              type: object
            type: array
          - type: 'null'
          title: Identified Dh
        identified_base:
          anyOf:
          - $ref: '#/components/schemas/Pose'
          - type: 'null'
          description: identified B_T_0 (mounting)
        identified_tool:
          anyOf:
          - $ref: '#/components/schemas/Pose'
          - type: 'null'
        applied_robot_id:
          anyOf:
          - type: integer
          - type: 'null'
          title: Applied Robot Id
        created_by:
          anyOf:
          - type: string
          - type: 'null'
          title: Created By
        created_at:
          type: string
          format: date-time
          title: Created At
        started_at:
          anyOf:
          - type: string
            format: date-time
          - type: 'null'
          title: Started At
        finished_at:
          anyOf:
          - type: string
            format: date-time
          - type: 'null'
          title: Finished At
      type: object
      required:
      - id
      - robot_id
      - campaign_ids
      - options
      - status
      - error
      - identified_dh
      - identified_tool
      - applied_robot_id
      - created_by
      - created_at
      - started_at
      - finished_at
      title: KinCalOut
    KinCalQueued:
      properties:
        id:
          type: integer
          title: Id
        status:
          type: string
          title: Status
      type: object
      required:
      - id
      - status
      title: KinCalQueued
    LPath:
      properties:
        points_y_world:
          items:
            items:
              type: number
              maximum: 1000000.0
              minimum: -1000000.0
            type: array
            maxItems: 3
            minItems: 3
            description: mm, each within +-1 km
          type: array
          maxItems: 100000
          minItems: 2
          title: Points Y World
        points_z_world:
          items:
            items:
              type: number
              maximum: 1000000.0
              minimum: -1000000.0
            type: array
            maxItems: 3
            minItems: 3
            description: mm, each within +-1 km
          type: array
          maxItems: 100000
          minItems: 2
          title: Points Z World
        origin_world:
          items:
            type: number
            maximum: 1000000.0
            minimum: -1000000.0
          type: array
          maxItems: 3
          minItems: 3
          title: Origin World
          description: mm, each within +-1 km
        origin_base:
          items:
            type: number
            maximum: 1000000.0
            minimum: -1000000.0
          type: array
          maxItems: 3
          minItems: 3
          title: Origin Base
          description: mm, each within +-1 km
      additionalProperties: false
      type: object
      required:
      - points_y_world
      - points_z_world
      - origin_world
      - origin_base
      title: LPath
      description: 'ELM paper: TCP points along Y_B (positive direction) and Z_B (negative direction),

        the measured corner O_A and its controller base coordinates.'
    LayoutIn:
      properties:
        base:
          type: integer
          maximum: 2147483647.0
          minimum: 0.0
          title: Base
          description: R number of the handshake, R[B+0]
          default: 100
        length:
          type: integer
          maximum: 10000.0
          minimum: 51.0
          title: Length
          description: 'R parameters in the block (layout version 2: at least 51, B+0..B+50)'
          default: 56
        num_r_params:
          anyOf:
          - type: integer
            maximum: 2147483647.0
            minimum: 51.0
          - type: 'null'
          title: Num R Params
          description: MD28050 $MC_MM_NUM_R_PARAM, when known
      additionalProperties: false
      type: object
      title: LayoutIn
    MarkerIn:
      properties:
        hfunction:
          anyOf:
          - type: string
            pattern: ^[Hh][0-9]{0,3}$
          - type: 'null'
          title: Hfunction
          description: H function marking a line (H10=<id>)
          default: H10
        comment_tag:
          anyOf:
          - type: string
            pattern: ^[A-Za-z_][A-Za-z0-9_]{0,31}$
          - type: 'null'
          title: Comment Tag
          description: comment tag (; PCS <id>)
          default: PCS
      additionalProperties: false
      type: object
      title: MarkerIn
    MeasurementPage:
      properties:
        total:
          type: integer
          title: Total
        offset:
          type: integer
          title: Offset
        limit:
          type: integer
          title: Limit
        points:
          items:
            $ref: '#/components/schemas/PointOut'
          type: array
          title: Points
      type: object
      required:
      - total
      - offset
      - limit
      - points
      title: MeasurementPage
    ModelCreate:
      properties:
        robot_id:
          type: integer
          maximum: 2147483647.0
          minimum: 1.0
          title: Robot Id
        kind:
          type: string
          title: Kind
          description: kriging | regional-kriging | elm | idw | kinematic | hybrid
        campaign_ids:
          items:
            type: integer
            maximum: 2147483647.0
            minimum: 1.0
          type: array
          minItems: 1
          title: Campaign Ids
        params:
          additionalProperties: true
          type: object
          title: Params
          description: parameters of the kind (its defaults for the rest; an unknown or invalid one is
            a 422 naming it); the stored model lists them all
        correction_limit_mm:
          anyOf:
          - type: number
            exclusiveMinimum: 0.0
          - type: 'null'
          title: Correction Limit Mm
          description: refuse corrections larger than this; default max(1.25 x training max error, training
            max + 0.5 mm)
      additionalProperties: false
      type: object
      required:
      - robot_id
      - kind
      - campaign_ids
      title: ModelCreate
    ModelOut:
      properties:
        id:
          type: integer
          title: Id
        robot_id:
          type: integer
          maximum: 2147483647.0
          minimum: 1.0
          title: Robot Id
        kind:
          type: string
          title: Kind
        campaign_ids:
          items:
            type: integer
          type: array
          title: Campaign Ids
        params:
          additionalProperties: true
          type: object
          title: Params
        status:
          type: string
          title: Status
          description: queued | running | ready | failed
        progress_pct:
          type: number
          title: Progress Pct
          description: training done, percent (the fit, then each cross-validation fold)
          default: 0.0
        error:
          anyOf:
          - type: string
          - type: 'null'
          title: Error
        metrics:
          anyOf:
          - additionalProperties: true
            type: object
          - type: 'null'
          title: Metrics
          description: k-fold cross-validated mm
        diagnostics:
          anyOf:
          - additionalProperties: true
            type: object
          - type: 'null'
          title: Diagnostics
        correction_limit_mm:
          anyOf:
          - type: number
          - type: 'null'
          title: Correction Limit Mm
        orientation:
          type: boolean
          title: Orientation
          description: 'true: a 6-DoF model (position and orientation errors); false: position-only'
          default: false
        orientation_limit_deg:
          anyOf:
          - type: number
          - type: 'null'
          title: Orientation Limit Deg
          description: largest accepted orientation correction (deg) of a 6-DoF model
        training_seconds:
          anyOf:
          - type: number
          - type: 'null'
          title: Training Seconds
        n_points:
          anyOf:
          - type: integer
          - type: 'null'
          title: N Points
        artifact_sha256:
          anyOf:
          - type: string
          - type: 'null'
          title: Artifact Sha256
        stale:
          items:
            type: string
          type: array
          title: Stale
          description: why the model is out of date
        active:
          type: boolean
          title: Active
          default: false
        created_by:
          anyOf:
          - type: string
          - type: 'null'
          title: Created By
        created_at:
          type: string
          format: date-time
          title: Created At
        started_at:
          anyOf:
          - type: string
            format: date-time
          - type: 'null'
          title: Started At
        finished_at:
          anyOf:
          - type: string
            format: date-time
          - type: 'null'
          title: Finished At
      type: object
      required:
      - id
      - robot_id
      - kind
      - campaign_ids
      - params
      - status
      - error
      - diagnostics
      - correction_limit_mm
      - training_seconds
      - n_points
      - artifact_sha256
      - created_by
      - created_at
      - started_at
      - finished_at
      title: ModelOut
    ModelQueued:
      properties:
        id:
          type: integer
          title: Id
        status:
          type: string
          title: Status
      type: object
      required:
      - id
      - status
      title: ModelQueued
    ModelReportOut:
      properties:
        model_id:
          type: integer
          title: Model Id
        title:
          type: string
          title: Title
        generated_at:
          type: string
          title: Generated At
        info:
          additionalProperties: true
          type: object
          title: Info
        n_points:
          type: integer
          title: N Points
        methods:
          items:
            type: string
          type: array
          title: Methods
          description: 'table rows: Uncompensated, then CV-predicted'
        table:
          additionalProperties: true
          type: object
          title: Table
          description: '{columns: [region or campaign..., all], rows: [{method, cells: [{n, mean_mm, min_mm,
            max_mm, rms_mm} | null]}]}'
        improvement:
          additionalProperties: true
          type: object
          title: Improvement
        axis_stats:
          additionalProperties: true
          type: object
          title: Axis Stats
        error_histograms:
          additionalProperties: true
          type: object
          title: Error Histograms
        cv_histogram:
          anyOf:
          - additionalProperties: true
            type: object
          - type: 'null'
          title: Cv Histogram
        error_vectors:
          additionalProperties: true
          type: object
          title: Error Vectors
        cv_source:
          type: string
          title: Cv Source
          description: how the CV residuals were obtained (recomputed in-process, k folds, seed)
        columns_are:
          type: string
          enum:
          - regions
          - campaigns
          title: Columns Are
        drill_run:
          anyOf:
          - additionalProperties: true
            type: object
          - type: 'null'
          title: Drill Run
          description: the model's /compensate answers from the audit log; null when none
        orientation:
          anyOf:
          - additionalProperties: true
            type: object
          - type: 'null'
          title: Orientation
          description: '6-DoF models: the orientation error before and after (cross-validated): rotation
            angle and perpendicularity (angle between the measured and the desired tool working axis),
            deg, overall and per region ({angle_before, angle_after, perpendicularity_before, perpendicularity_after,
            regions: {name: ...}}); null for a position-only model'
        acceptance:
          anyOf:
          - additionalProperties: true
            type: object
          - type: 'null'
          title: Acceptance
          description: '{tolerance_mm, method, criterion, regions: [{region, n, mean_mm, max_mm, margin_mm,
            pass}], verdict: PASS | FAIL | null without a tolerance}'
        iso9283:
          items:
            additionalProperties: true
            type: object
          type: array
          title: Iso9283
          description: 'per training campaign: {campaign_id, iso9283, label, poses: [{cycles, ap_mm, rp_mm,
            ...}], distinct}; AP_p and RP_l from poses with >= 30 cycles, else labelled not ISO 9283'
        notes:
          items:
            type: string
          type: array
          title: Notes
      type: object
      required:
      - model_id
      - title
      - generated_at
      - info
      - n_points
      - methods
      - table
      - improvement
      - axis_stats
      - error_histograms
      - cv_histogram
      - error_vectors
      - cv_source
      - columns_are
      - drill_run
      - notes
      title: ModelReportOut
      description: A model's accuracy report (Li et al. 2023, Table 4 layout); also as PNG and HTML (Accept).
    NcCompensateOut:
      properties:
        program:
          type: string
          title: Program
          description: the rewritten program; every other byte unchanged
        marked:
          type: integer
          title: Marked
        rewritten:
          type: integer
          title: Rewritten
        refused:
          type: integer
          title: Refused
        model_id:
          anyOf:
          - type: integer
          - type: 'null'
          title: Model Id
        lines:
          items:
            $ref: '#/components/schemas/NcLineOut'
          type: array
          title: Lines
      type: object
      required:
      - program
      - marked
      - rewritten
      - refused
      - model_id
      - lines
      title: NcCompensateOut
    NcConfigurationOut:
      properties:
        status:
          anyOf:
          - type: integer
          - type: 'null'
          title: Status
          description: STAT bits, None when not known
        turn:
          anyOf:
          - type: integer
          - type: 'null'
          title: Turn
          description: TU bits (KUKA T), None when not known
        source:
          type: string
          enum:
          - programmed
          - carried
          - unknown
          title: Source
        solved_status:
          anyOf:
          - type: integer
          - type: 'null'
          title: Solved Status
          description: 'STAT (KUKA S) the line was solved in: the configuration to command'
        solved_turn:
          anyOf:
          - type: integer
          - type: 'null'
          title: Solved Turn
          description: TU (KUKA T) the line was solved in
      type: object
      required:
      - status
      - turn
      - source
      title: NcConfigurationOut
      description: 'STAT/TU of a marked block: PTP blocks program it (STAT modal, TU per block), CP blocks

        carry the STAT they start from (turn unknown: a CP path may flip a TU bit).'
    NcLineOut:
      properties:
        line:
          type: integer
          title: Line
          description: 1-based line number in the program text
        block_number:
          anyOf:
          - type: integer
          - type: 'null'
          title: Block Number
        point_id:
          anyOf:
          - type: integer
          - type: 'null'
          title: Point Id
        status:
          type: string
          enum:
          - rewritten
          - refused
          - no_result
          title: Status
        region:
          anyOf:
          - type: string
          - type: 'null'
          title: Region
        correction:
          anyOf:
          - items:
              type: number
            type: array
            maxItems: 3
            minItems: 3
            description: mm
          - type: 'null'
          title: Correction
          description: c - p, mm, base frame
        correction_mm:
          anyOf:
          - type: number
          - type: 'null'
          title: Correction Mm
        rotation_deg:
          anyOf:
          - type: number
          - type: 'null'
          title: Rotation Deg
        refusal:
          anyOf:
          - type: string
          - type: 'null'
          title: Refusal
          description: stable code (NC_REFUSALS or a compensation code)
        detail:
          type: string
          title: Detail
        warnings:
          items:
            type: string
          type: array
          title: Warnings
        nc_before:
          anyOf:
          - items:
              type: number
            type: array
          - type: 'null'
          title: Nc Before
          description: the block's six NC values
        nc_after:
          anyOf:
          - items:
              type: number
            type: array
          - type: 'null'
          title: Nc After
          description: the rewritten six NC values
        construct:
          anyOf:
          - type: string
          - type: 'null'
          title: Construct
          description: what an unresolved_construct refusal is about, as the program writes it (G111,
            AP/RP, CYCLE81, MCALL CYCLE81, FOR, GOTOF, A3/B3/C3, G18, ...)
        configuration:
          anyOf:
          - $ref: '#/components/schemas/NcConfigurationOut'
          - type: 'null'
          description: the block's 840D configuration (STAT/TU) as the program states it
      type: object
      required:
      - line
      - block_number
      - point_id
      - status
      - region
      - correction
      - correction_mm
      - rotation_deg
      - refusal
      - detail
      - warnings
      - nc_before
      - nc_after
      title: NcLineOut
    PcsSettingsIn:
      properties:
        angle_convention:
          $ref: '#/components/schemas/AngleConventionIn'
        base_T_wcs:
          anyOf:
          - $ref: '#/components/schemas/PoseIn'
          - type: 'null'
          description: workpiece frame (G54...) in the robot base frame; null = identity
        layout:
          $ref: '#/components/schemas/LayoutIn'
        marker:
          $ref: '#/components/schemas/MarkerIn'
        tools:
          patternProperties:
            ^[1-9][0-9]{0,4}$:
              $ref: '#/components/schemas/Pose'
          propertyNames:
            description: D number 1..32000
          type: object
          title: Tools
          description: 'D number -> the controller''s tool data for it (W_T_T, flange frame). Empty: the
            reported D number is not checked. Otherwise a request must report its D number, mapped to
            the robot''s default tool (tool_mismatch otherwise)'
      additionalProperties: false
      type: object
      title: PcsSettingsIn
      description: All of a robot's 840D settings; what is omitted takes its default.
    PcsSettingsOut:
      properties:
        robot_id:
          type: integer
          title: Robot Id
        configured:
          type: boolean
          title: Configured
          description: 'false: nobody set them, these are the defaults'
        angle_convention:
          additionalProperties: true
          type: object
          title: Angle Convention
        base_T_wcs:
          anyOf:
          - $ref: '#/components/schemas/Pose'
          - type: 'null'
        layout:
          additionalProperties: true
          type: object
          title: Layout
        marker:
          additionalProperties: true
          type: object
          title: Marker
        tools:
          additionalProperties:
            $ref: '#/components/schemas/Pose'
          type: object
          title: Tools
          description: D number -> tool data
        words:
          items:
            type: string
          type: array
          title: Words
          description: the six NC words in pose order (X Y Z and angles)
        kuka_R_nc:
          items:
            items:
              type: number
            type: array
          type: array
          title: Kuka R Nc
      type: object
      required:
      - robot_id
      - configured
      - angle_convention
      - base_T_wcs
      - layout
      - marker
      - tools
      - words
      - kuka_R_nc
      title: PcsSettingsOut
    PlanJobQueued:
      properties:
        id:
          type: integer
          title: Id
          description: 'analysis job id: poll GET /api/v1/analysis/jobs/{id}'
        kind:
          type: string
          title: Kind
          description: calibration-plan
        status:
          type: string
          title: Status
      type: object
      required:
      - id
      - kind
      - status
      title: PlanJobQueued
    PointOut:
      properties:
        seq:
          type: integer
          title: Seq
        label:
          anyOf:
          - type: string
          - type: 'null'
          title: Label
        frame:
          type: string
          title: Frame
        joints:
          items:
            type: number
          type: array
          title: Joints
        raw:
          items:
            type: number
          type: array
          title: Raw
          description: as uploaded, in 'frame'
        measured:
          items:
            type: number
          type: array
          title: Measured
          description: base frame, mm
        nominal:
          items:
            type: number
          type: array
          title: Nominal
          description: nominal TCP position with the campaign tool
        error:
          items:
            type: number
          type: array
          title: Error
          description: measured - nominal, base frame, mm
        measured_abc:
          anyOf:
          - items:
              type: number
            type: array
          - type: 'null'
          title: Measured Abc
          description: '6-DoF points: measured orientation, base frame, KUKA A, B, C deg'
        orientation_error:
          anyOf:
          - items:
              type: number
            type: array
          - type: 'null'
          title: Orientation Error
          description: '6-DoF points: rotvec(R_measured . R_nominal^T), base frame, deg'
        std:
          anyOf:
          - items:
              type: number
            type: array
          - type: 'null'
          title: Std
          description: per-axis std of the position as measured (axes of 'frame'), mm
        temperature_c:
          anyOf:
          - type: number
          - type: 'null'
          title: Temperature C
        timestamp:
          anyOf:
          - type: string
          - type: 'null'
          title: Timestamp
          description: as written in the imported file
      type: object
      required:
      - seq
      - label
      - frame
      - joints
      - raw
      - measured
      - nominal
      - error
      title: PointOut
    Pose:
      properties:
        x:
          type: number
          title: X
        y:
          type: number
          title: Y
        z:
          type: number
          title: Z
        a:
          type: number
          title: A
          default: 0.0
        b:
          type: number
          title: B
          default: 0.0
        c:
          type: number
          title: C
          default: 0.0
      additionalProperties: false
      type: object
      required:
      - x
      - y
      - z
      title: Pose
      description: Position (mm) and KUKA A, B, C (deg, intrinsic Z-Y'-X'').
    PoseIn:
      properties:
        x:
          type: number
          maximum: 1000000.0
          minimum: -1000000.0
          title: X
        y:
          type: number
          maximum: 1000000.0
          minimum: -1000000.0
          title: Y
        z:
          type: number
          maximum: 1000000.0
          minimum: -1000000.0
          title: Z
        a:
          type: number
          title: A
          default: 0.0
        b:
          type: number
          title: B
          default: 0.0
        c:
          type: number
          title: C
          default: 0.0
      additionalProperties: false
      type: object
      required:
      - x
      - y
      - z
      title: PoseIn
      description: 'A pose given as input (a tool, a base frame, a region centre, a target): position

        bounded by :data:`MAX_LENGTH_MM`. ``Pose`` itself stays unbounded for answers (a forward

        kinematics result may lie farther out than any input).'
    PosePlanOut:
      properties:
        joints:
          items:
            items:
              type: number
            type: array
          type: array
          title: Joints
        indices:
          items:
            type: integer
          type: array
          title: Indices
        criterion:
          type: string
          title: Criterion
        index_value:
          type: number
          title: Index Value
        condition_number:
          type: number
          title: Condition Number
        parameters:
          items:
            type: string
          type: array
          title: Parameters
      type: object
      required:
      - joints
      - indices
      - criterion
      - index_value
      - condition_number
      - parameters
      title: PosePlanOut
    PosePlanRequest:
      properties:
        n:
          type: integer
          maximum: 5000.0
          minimum: 1.0
          title: N
        candidates:
          anyOf:
          - items:
              items:
                type: number
              type: array
              maxItems: 6
              minItems: 6
              description: six axis values in degrees (A1..A6)
            type: array
            maxItems: 20000
            minItems: 1
          - type: 'null'
          title: Candidates
          description: 'default: n_candidates random configurations inside the limits'
        n_candidates:
          type: integer
          maximum: 20000.0
          minimum: 1.0
          title: N Candidates
          default: 1000
        criterion:
          type: string
          enum:
          - D
          - O1
          title: Criterion
          default: D
        seed:
          type: integer
          maximum: 4294967295.0
          minimum: 0.0
          title: Seed
          default: 0
      additionalProperties: false
      type: object
      required:
      - n
      title: PosePlanRequest
      description: 'Pick ``n`` of the candidate configurations maximizing an observability index. The
        work

        grows as n x candidates: up to 100 000 in the request, up to 10 000 000 as a job.'
    PositionsOut:
      properties:
        positions:
          items:
            items:
              type: number
            type: array
          type: array
          title: Positions
          description: campaign base frame, mm
      type: object
      required:
      - positions
      title: PositionsOut
    PredictOut:
      properties:
        errors:
          items:
            items:
              type: number
            type: array
          type: array
          title: Errors
          description: predicted measured - nominal, base frame, mm
        extrapolation:
          items:
            type: boolean
          type: array
          title: Extrapolation
          description: 'per configuration: beyond the model''s extrapolation threshold'
      type: object
      required:
      - errors
      - extrapolation
      title: PredictOut
    PredictRequest:
      properties:
        joints:
          anyOf:
          - items:
              items:
                type: number
              type: array
              maxItems: 6
              minItems: 6
              description: six axis values in degrees (A1..A6)
            type: array
            maxItems: 100000
            minItems: 1
          - type: 'null'
          title: Joints
        campaign_id:
          anyOf:
          - type: integer
            maximum: 2147483647.0
            minimum: 1.0
          - type: 'null'
          title: Campaign Id
        region:
          anyOf:
          - type: string
          - type: 'null'
          title: Region
          description: 'regional models: the region of the joints (campaigns know theirs)'
      additionalProperties: false
      type: object
      title: PredictRequest
    PresetOut:
      properties:
        name:
          type: string
          title: Name
        description:
          type: string
          title: Description
        dh:
          items:
            $ref: '#/components/schemas/DHRow'
          type: array
          title: Dh
        joint_limits:
          items:
            items:
              type: number
            type: array
          type: array
          title: Joint Limits
        default_tool:
          $ref: '#/components/schemas/Pose'
      type: object
      required:
      - name
      - description
      - dh
      - joint_limits
      - default_tool
      title: PresetOut
    RegionCreate:
      properties:
        name:
          type: string
          maxLength: 100
          minLength: 1
          pattern: ^[A-Za-z0-9][A-Za-z0-9 _.\-]*$
          title: Name
        center:
          $ref: '#/components/schemas/PoseIn'
          description: '{TDR}: desired TCP frame at the region centre, base frame'
        max_angle_deg:
          type: number
          maximum: 180.0
          exclusiveMinimum: 0.0
          title: Max Angle Deg
        bounds:
          anyOf:
          - $ref: '#/components/schemas/Bounds'
          - type: 'null'
      additionalProperties: false
      type: object
      required:
      - name
      - center
      - max_angle_deg
      title: RegionCreate
    RegionOut:
      properties:
        id:
          type: integer
          title: Id
        robot_id:
          type: integer
          title: Robot Id
        name:
          type: string
          title: Name
        center:
          $ref: '#/components/schemas/Pose'
        max_angle_deg:
          type: number
          title: Max Angle Deg
        bounds:
          anyOf:
          - $ref: '#/components/schemas/Bounds'
          - type: 'null'
        tool:
          anyOf:
          - $ref: '#/components/schemas/Pose'
          - type: 'null'
          description: current WR_T_TDR
        tool_method:
          anyOf:
          - type: string
          - type: 'null'
          title: Tool Method
        tool_diagnostics:
          anyOf:
          - additionalProperties: true
            type: object
          - type: 'null'
          title: Tool Diagnostics
        tool_by:
          anyOf:
          - type: string
          - type: 'null'
          title: Tool By
        tool_at:
          anyOf:
          - type: string
            format: date-time
          - type: 'null'
          title: Tool At
        created_at:
          type: string
          format: date-time
          title: Created At
      type: object
      required:
      - id
      - robot_id
      - name
      - center
      - max_angle_deg
      - bounds
      - created_at
      title: RegionOut
    RegionRef:
      properties:
        region_id:
          type: integer
          maximum: 2147483647.0
          minimum: 1.0
          title: Region Id
      additionalProperties: false
      type: object
      required:
      - region_id
      title: RegionRef
    RegionToolSet:
      properties:
        tool:
          anyOf:
          - $ref: '#/components/schemas/PoseIn'
          - type: 'null'
          description: known WR_T_TDR
        joints:
          anyOf:
          - items:
              type: number
            type: array
            maxItems: 6
            minItems: 6
            description: six axis values in degrees (A1..A6)
          - type: 'null'
          title: Joints
          description: axis values at the region centre
        measured_tcp_world:
          anyOf:
          - $ref: '#/components/schemas/PoseIn'
          - type: 'null'
        targets_tool:
          anyOf:
          - items:
              items:
                type: number
                maximum: 1000000.0
                minimum: -1000000.0
              type: array
              maxItems: 3
              minItems: 3
              description: mm, each within +-1 km
            type: array
            minItems: 3
          - type: 'null'
          title: Targets Tool
        targets_world:
          anyOf:
          - items:
              items:
                type: number
                maximum: 1000000.0
                minimum: -1000000.0
              type: array
              maxItems: 3
              minItems: 3
              description: mm, each within +-1 km
            type: array
            minItems: 3
          - type: 'null'
          title: Targets World
        campaign_id:
          anyOf:
          - type: integer
            maximum: 2147483647.0
            minimum: 1.0
          - type: 'null'
          title: Campaign Id
        fit:
          anyOf:
          - type: string
            const: translation
          - type: 'null'
          title: Fit
      additionalProperties: false
      type: object
      title: RegionToolSet
      description: 'One of: a known tool; a 6-DoF measured TCP frame; tool targets (Kabsch); a campaign
        fit.'
    RobotCreate:
      properties:
        name:
          type: string
          maxLength: 100
          minLength: 1
          pattern: ^[A-Za-z0-9][A-Za-z0-9 _.\-]*$
          title: Name
        preset:
          anyOf:
          - type: string
          - type: 'null'
          title: Preset
          description: see GET /api/v1/robot-presets
        dh:
          anyOf:
          - items:
              $ref: '#/components/schemas/DHRow'
            type: array
            maxItems: 6
            minItems: 6
          - type: 'null'
          title: Dh
        joint_limits:
          anyOf:
          - items:
              items:
                type: number
              type: array
              maxItems: 2
              minItems: 2
            type: array
            maxItems: 6
            minItems: 6
          - type: 'null'
          title: Joint Limits
        default_tool:
          anyOf:
          - $ref: '#/components/schemas/PoseIn'
          - type: 'null'
          description: W_T_T of the controller's default tool
        base:
          anyOf:
          - $ref: '#/components/schemas/PoseIn'
          - type: 'null'
          description: mounting B_T_0; identity by default
      additionalProperties: false
      type: object
      required:
      - name
      title: RobotCreate
    RobotOut:
      properties:
        id:
          type: integer
          title: Id
        name:
          type: string
          title: Name
        version:
          type: integer
          title: Version
        parent_id:
          anyOf:
          - type: integer
          - type: 'null'
          title: Parent Id
        preset:
          anyOf:
          - type: string
          - type: 'null'
          title: Preset
        dh:
          items:
            $ref: '#/components/schemas/DHRow'
          type: array
          title: Dh
        joint_limits:
          items:
            items:
              type: number
            type: array
          type: array
          title: Joint Limits
        default_tool:
          $ref: '#/components/schemas/Pose'
        base:
          $ref: '#/components/schemas/Pose'
        world_T_base:
          anyOf:
          - $ref: '#/components/schemas/Pose'
          - type: 'null'
          description: current calibrated World_T_BR
        created_at:
          type: string
          format: date-time
          title: Created At
      type: object
      required:
      - id
      - name
      - version
      - parent_id
      - preset
      - dh
      - joint_limits
      - default_tool
      - base
      - created_at
      title: RobotOut
    SamplingPlanOut:
      properties:
        poses:
          items:
            $ref: '#/components/schemas/Pose'
          type: array
          title: Poses
        joints:
          items:
            anyOf:
            - items:
                type: number
              type: array
            - type: 'null'
          type: array
          title: Joints
          description: null where IK refused the pose
        refusals:
          items:
            additionalProperties: true
            type: object
          type: array
          title: Refusals
        strategy:
          type: string
          title: Strategy
          default: lhs
        predicted_variance_mm2:
          anyOf:
          - items:
              type: number
            type: array
          - type: 'null'
          title: Predicted Variance Mm2
          description: 'strategy uncertainty: each pick''s predictive variance (trace of its covariance,
            mm^2) when it was picked'
      type: object
      required:
      - poses
      - joints
      - refusals
      title: SamplingPlanOut
    SamplingPlanRequest:
      properties:
        n:
          type: integer
          maximum: 10000.0
          minimum: 1.0
          title: N
          default: 100
        size_mm:
          items:
            type: number
            maximum: 2000000.0
            minimum: 0.0
          type: array
          maxItems: 3
          minItems: 3
          title: Size Mm
          default:
          - 300.0
          - 300.0
          - 500.0
        seed:
          type: integer
          maximum: 4294967295.0
          minimum: 0.0
          title: Seed
          default: 0
        tool:
          type: string
          enum:
          - default
          - region
          title: Tool
          description: 'tool used to solve joints: the region''s current tool or default'
          default: region
        strategy:
          type: string
          enum:
          - lhs
          - uncertainty
          title: Strategy
          description: 'lhs: n Latin hypercube positions; uncertainty: of a Latin hypercube pool of `candidates`
            positions, the n reachable ones (IK-feasible in a configuration the model was trained in)
            where the model (`model_id`) knows least, picked greedily with the variance update after each
            pick'
          default: lhs
        model_id:
          anyOf:
          - type: integer
            maximum: 2147483647.0
            minimum: 1.0
          - type: 'null'
          title: Model Id
          description: the trained model (strategy uncertainty)
        candidates:
          type: integer
          maximum: 5000.0
          minimum: 1.0
          title: Candidates
          description: pool size (strategy uncertainty)
          default: 2000
      additionalProperties: false
      type: object
      title: SamplingPlanRequest
      description: 'Latin hypercube positions in a box around the region centre (seed: 100 in 300x300x500).'
    SemivariogramBin:
      properties:
        h_deg:
          type: number
          title: H Deg
          description: bin centre, joint distance ||q_i - q_j|| (deg)
        gamma_mm2:
          anyOf:
          - type: number
          - type: 'null'
          title: Gamma Mm2
          description: semivariance (mm^2); null for an empty bin
        count:
          type: integer
          title: Count
          description: pairs in the bin
      type: object
      required:
      - h_deg
      - gamma_mm2
      - count
      title: SemivariogramBin
    SemivariogramOut:
      properties:
        campaign_id:
          type: integer
          title: Campaign Id
        axis:
          type: string
          enum:
          - x
          - y
          - z
          - norm
          title: Axis
          description: 'x, y, z: that error component (base frame); norm: the error vector (seed eq. 5,
            the sum of the three axis semivariograms)'
        n_points:
          type: integer
          title: N Points
        max_lag_deg:
          type: number
          title: Max Lag Deg
        unit_h:
          type: string
          title: Unit H
          default: deg
        unit_gamma:
          type: string
          title: Unit Gamma
          default: mm^2
        bins:
          items:
            $ref: '#/components/schemas/SemivariogramBin'
          type: array
          title: Bins
        variance_mm2:
          type: number
          title: Variance Mm2
          description: 'sample variance: the sill of uncorrelated errors'
        n_pairs:
          type: integer
          title: N Pairs
          description: pairs the bins were computed from
        pairs_total:
          type: integer
          title: Pairs Total
          description: n (n - 1) / 2, every pair of the campaign
        sampled:
          type: boolean
          title: Sampled
          description: 'true above 2 000 000 pairs: that many pairs drawn at random (seeded, reproducible)
            instead of all; each bin''s gamma is then a sample mean'
        seed:
          anyOf:
          - type: integer
          - type: 'null'
          title: Seed
          description: seed of the pair sample; null when exact
        model:
          anyOf:
          - additionalProperties: true
            type: object
          - type: 'null'
          title: Model
          description: fitted variogram model (kind, nugget, sill, range...); null if none fitted
        curve:
          anyOf:
          - additionalProperties:
              items:
                type: number
              type: array
            type: object
          - type: 'null'
          title: Curve
          description: 'the fitted model on a fine grid: {h_deg: [...], gamma_mm2: [...]}'
      type: object
      required:
      - campaign_id
      - axis
      - n_points
      - max_lag_deg
      - bins
      - variance_mm2
      - n_pairs
      - pairs_total
      - sampled
      - seed
      - model
      - curve
      title: SemivariogramOut
    StaleActive:
      properties:
        robot_id:
          type: integer
          title: Robot Id
        model_id:
          type: integer
          title: Model Id
        reasons:
          items:
            type: string
          type: array
          title: Reasons
      type: object
      required:
      - robot_id
      - model_id
      - reasons
      title: StaleActive
    Stats:
      properties:
        mean:
          type: number
          title: Mean
        max:
          type: number
          title: Max
        rms:
          type: number
          title: Rms
      type: object
      required:
      - mean
      - max
      - rms
      title: Stats
    TcpCalibrationOut:
      properties:
        tool_xyz:
          items:
            type: number
          type: array
          title: Tool Xyz
          description: TCP translation in {W}, mm
        point_base:
          items:
            type: number
          type: array
          title: Point Base
          description: the touched point, base frame, mm
        residuals_mm:
          items:
            type: number
          type: array
          title: Residuals Mm
        rms_mm:
          type: number
          title: Rms Mm
        condition_number:
          type: number
          title: Condition Number
        tool:
          $ref: '#/components/schemas/Pose'
          description: default tool with this translation (rotation kept)
      type: object
      required:
      - tool_xyz
      - point_base
      - residuals_mm
      - rms_mm
      - condition_number
      - tool
      title: TcpCalibrationOut
    TcpCalibrationRequest:
      properties:
        joints:
          items:
            items:
              type: number
            type: array
            maxItems: 6
            minItems: 6
            description: six axis values in degrees (A1..A6)
          type: array
          maxItems: 1000
          minItems: 4
          title: Joints
        max_condition:
          type: number
          exclusiveMinimum: 1.0
          title: Max Condition
          default: 100.0
      additionalProperties: false
      type: object
      required:
      - joints
      title: TcpCalibrationRequest
      description: 'XYZ 4-point (ELM paper): >= 4 configurations whose TCP touched one point.'
    TcpUncertaintyRequest:
      properties:
        robot_id:
          type: integer
          maximum: 2147483647.0
          minimum: 1.0
          title: Robot Id
        n:
          type: integer
          maximum: 5000.0
          minimum: 10.0
          title: N
          description: random configurations inside the joint limits
          default: 500
        joint_error_deg:
          type: number
          maximum: 10.0
          minimum: 0.0
          title: Joint Error Deg
          description: joint errors uniform in +-this per axis (deg)
          default: 0.1
        tcp_errors_mm:
          items:
            type: number
            maximum: 100.0
            minimum: 0.0
          type: array
          maxItems: 6
          minItems: 1
          title: Tcp Errors Mm
          description: 'TCP calibration error levels: uniform in +-e mm per tool axis'
        tcp_rotation_error_deg:
          type: number
          maximum: 10.0
          minimum: 0.0
          title: Tcp Rotation Error Deg
          description: tool rotation error, uniform in +-r deg per rotation-vector component
          default: 0.0
        seed:
          type: integer
          maximum: 4294967295.0
          minimum: 0.0
          title: Seed
          default: 0
        joint_errors:
          type: string
          enum:
          - per_set
          - shared
          title: Joint Errors
          description: per_set (every configuration draws its own joint errors) or shared (one joint error
            vector for the study, eq. 7/9/11 as printed)
          default: per_set
        joint_ranges_deg:
          anyOf:
          - items:
              items:
                type: number
              type: array
              maxItems: 2
              minItems: 2
            type: array
            maxItems: 6
            minItems: 6
          - type: 'null'
          title: Joint Ranges Deg
          description: '[[min, max] per axis] (deg): draw the configurations in this sub-box of the joint
            limits (a drilling region) instead of the whole range'
      additionalProperties: false
      type: object
      required:
      - robot_id
      title: TcpUncertaintyRequest
      description: Li et al. 2023, Sec. 2.1 (eq. 7-8, Figs 3-5) on the robot's DH and default tool.
    UploadResult:
      properties:
        count:
          type: integer
          title: Count
        total:
          type: integer
          title: Total
          description: points in the campaign after this upload
      type: object
      required:
      - count
      - total
      title: UploadResult
    ValidationIssue:
      properties:
        loc:
          items:
            anyOf:
            - type: string
            - type: integer
          title: Loc
          type: array
        msg:
          title: Msg
          type: string
        type:
          anyOf:
          - type: string
          - type: 'null'
          default: null
          title: Type
      required:
      - loc
      - msg
      title: ValidationIssue
      type: object
    Problem:
      description: RFC 9457 problem details (``application/problem+json``).
      properties:
        type:
          default: about:blank
          title: Type
          type: string
        title:
          title: Title
          type: string
        status:
          title: Status
          type: integer
        detail:
          anyOf:
          - type: string
          - type: 'null'
          default: null
          title: Detail
        code:
          anyOf:
          - type: string
          - type: 'null'
          default: null
          description: stable refusal code (outside_region, unreachable, ...)
          title: Code
        errors:
          anyOf:
          - items:
              $ref: '#/components/schemas/ValidationIssue'
            type: array
          - type: 'null'
          default: null
          title: Errors
      required:
      - title
      - status
      title: Problem
      type: object
    PointIn:
      additionalProperties: false
      properties:
        joints:
          description: six axis values in degrees (A1..A6)
          items:
            type: number
          maxItems: 6
          minItems: 6
          title: Joints
          type: array
        measured:
          description: mm, each within +-1 km
          items:
            maximum: 1000000.0
            minimum: -1000000.0
            type: number
          maxItems: 3
          minItems: 3
          title: Measured
          type: array
        label:
          anyOf:
          - maxLength: 200
            type: string
          - type: 'null'
          default: null
          title: Label
        measured_abc:
          anyOf:
          - description: mm
            items:
              type: number
            maxItems: 3
            minItems: 3
            type: array
          - type: 'null'
          default: null
          description: '6-DoF: measured orientation in ''frame'', KUKA A, B, C deg'
          title: Measured Abc
        std:
          anyOf:
          - items:
              maximum: 1000000.0
              minimum: 0
              type: number
            maxItems: 3
            minItems: 3
            type: array
          - type: 'null'
          default: null
          description: per-axis std of the position, mm (>= 0)
          title: Std
        temperature_c:
          anyOf:
          - maximum: 150.0
            minimum: -60.0
            type: number
          - type: 'null'
          default: null
          description: deg C, within -60 to 150 (outside it the sensor or the unit is wrong)
          title: Temperature C
        timestamp:
          anyOf:
          - maxLength: 64
            type: string
          - type: 'null'
          default: null
          title: Timestamp
      required:
      - joints
      - measured
      title: PointIn
      type: object
    MeasurementUpload:
      additionalProperties: false
      description: 'JSON body of a measurement upload (``text/csv`` is accepted too). The optional columns

        (measured_abc, std, temperature_c, timestamp) are given for every point or for none.'
      properties:
        frame:
          default: world
          enum:
          - world
          - base
          title: Frame
          type: string
        points:
          items:
            $ref: '#/components/schemas/PointIn'
          minItems: 1
          title: Points
          type: array
      required:
      - points
      title: MeasurementUpload
      type: object
  securitySchemes:
    APIKeyHeader:
      type: apiKey
      description: 'API key (roles: admin, engineer, hmi)'
      in: header
      name: X-API-Key

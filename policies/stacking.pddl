; Stacking under perceptual uncertainty: blocks world plus two information actions.
;
; Blocks are of type `block`; the table is the constant `table` of type `surface`.
; `support` is "anything a block can stand on" (a block or the table). The table is
; always clear: nothing ever deletes (clear table), so `place-on-table` needs no
; clear precondition and any number of blocks can stand on it.
;
; Mapping to nesy_maniskill.symbolic.actions.SymbolicAction:
;   (pick ?x ?from)        -> pick(x)            ; ?from is implied by the state
;   (place ?x ?y)          -> place(x, y)
;   (place-on-table ?x)    -> place(x, table)
;   (look_closer ?x)       -> look_closer(x)
;   (push_obstacle ?o ?x)  -> push_obstacle(o, x)
;
; (known ?x): the relations of ?x are known with certainty. Only the information
; actions add it, so a planner's relevance analysis drops them whenever no
; (known ...) atom is in the goal.
; A held block is not clear (as in classic blocks world): a goal (clear ?x) asks
; for ?x to stand free with nothing on it.
; leftof / closeto / touching describe the scene as perceived; pick and place do
; not predict how they change, push_obstacle separates the pushed pair.

(define (domain stacking)
  (:requirements :strips :typing)
  (:types support - object
          block surface - support)
  (:constants table - surface)
  (:predicates
    (on ?x - block ?y - support)
    (clear ?x - support)
    (holding ?x - block)
    (handempty)
    (leftof ?x - block ?y - block)
    (closeto ?x - block ?y - block)
    (touching ?x - block ?y - block)
    (known ?x - block))

  (:action pick
    :parameters (?x - block ?from - support)
    :precondition (and (on ?x ?from) (clear ?x) (handempty))
    :effect (and (holding ?x) (clear ?from)
                 (not (on ?x ?from)) (not (clear ?x)) (not (handempty))))

  (:action place
    :parameters (?x - block ?y - block)
    :precondition (and (holding ?x) (clear ?y))
    :effect (and (on ?x ?y) (clear ?x) (handempty)
                 (not (holding ?x)) (not (clear ?y))))

  (:action place-on-table
    :parameters (?x - block)
    :precondition (holding ?x)
    :effect (and (on ?x table) (clear ?x) (handempty) (not (holding ?x))))

  (:action look_closer
    :parameters (?x - block)
    :precondition (handempty)
    :effect (known ?x))

  (:action push_obstacle
    :parameters (?o - block ?x - block)
    :precondition (and (handempty) (clear ?o) (on ?o table) (closeto ?o ?x))
    :effect (and (known ?x)
                 (not (closeto ?o ?x)) (not (closeto ?x ?o))
                 (not (touching ?o ?x)) (not (touching ?x ?o)))))
